#include "core/csv.hpp"

#include <algorithm>
#include <cmath>

#include "core/detail_mesh_io.hpp"
#include "core/error.hpp"

namespace arteria {

namespace {

std::vector<std::string> splitFields(std::string_view line) {
  std::vector<std::string> fields;
  for (std::size_t start = 0;;) {
    const std::size_t comma = line.find(',', start);
    fields.emplace_back(detail::trim(line.substr(start, comma == std::string_view::npos ? comma : comma - start)));
    if (comma == std::string_view::npos) return fields;
    start = comma + 1;
  }
}

}  // namespace

bool parseCsvNumber(std::string_view text, double& out) { return detail::parseNumber(text, out); }

int CsvTable::column(std::string_view name) const {
  const std::string wanted = detail::lowerAscii(name);
  for (std::size_t i = 0; i < header.size(); ++i)
    if (detail::lowerAscii(header[i]) == wanted) return static_cast<int>(i);
  return -1;
}

double CsvTable::number(std::size_t r, int c) const {
  const std::string& text = rows[r][static_cast<std::size_t>(c)];
  const std::string at = "line " + std::to_string(line[r]) + ": column '" + header[static_cast<std::size_t>(c)] + "' ";
  double v = 0;
  if (!parseCsvNumber(text, v)) throw IoError(file, at + "is not a number: '" + text + "'");
  if (!std::isfinite(v)) throw IoError(file, at + "is not finite");
  return v;
}

CsvTable parseCsv(std::string_view bytes, const std::filesystem::path& file) {
  CsvTable t;
  t.file = file;
  bool have_header = false;
  std::size_t line_no = 0, pos = 0;
  while (pos < bytes.size()) {
    std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string_view::npos) eol = bytes.size();
    const std::string_view line = detail::trim(bytes.substr(pos, eol - pos));
    pos = eol + 1;
    ++line_no;
    if (line.empty() || line.front() == '#') continue;
    std::vector<std::string> fields = splitFields(line);
    if (!have_header) {
      for (std::string& name : fields) std::erase(name, '"');
      t.header = std::move(fields);
      have_header = true;
      continue;
    }
    if (fields.size() != t.header.size())
      throw IoError(file, "line " + std::to_string(line_no) + ": " + std::to_string(fields.size()) +
                              " fields, the header has " + std::to_string(t.header.size()));
    t.rows.push_back(std::move(fields));
    t.line.push_back(line_no);
  }
  if (!have_header) throw IoError(file, "no header line");
  return t;
}

CsvTable readCsv(const std::filesystem::path& file) { return parseCsv(detail::readWholeFile(file), file); }

}  // namespace arteria
