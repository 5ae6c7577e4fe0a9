// Comma-separated tables as the tools read them (points, pressures, region labels): a
// header line naming the columns, then data rows with as many fields. Blank lines and lines
// starting with '#' are skipped; fields are trimmed; header names lose their quotes.
// Every problem is an IoError naming the file and the line.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace arteria {

struct CsvTable {
  std::filesystem::path file;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  // each as long as the header
  std::vector<std::size_t> line;               // file line (1-based) of each row

  // Index of the column named `name` (ASCII case-insensitive); -1 if there is none.
  int column(std::string_view name) const;
  // The finite number in row r, column c; IoError "line N: column 'name' is not a
  // number: '...'" (or "... is not finite") otherwise.
  double number(std::size_t r, int c) const;
};

// A whole field as a number ("1.5", "-3", "1e-3", also "nan"); false on anything else.
bool parseCsvNumber(std::string_view text, double& out);

// `bytes` is the file's content; `file` names it in errors. IoError when there is no
// header or a row's field count differs from the header's.
CsvTable parseCsv(std::string_view bytes, const std::filesystem::path& file);
// The same from a file (IoError if it is missing, empty or unreadable).
CsvTable readCsv(const std::filesystem::path& file);

}  // namespace arteria
