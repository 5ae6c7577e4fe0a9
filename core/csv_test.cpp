#include "core/csv.hpp"

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace arteria {
namespace {

std::string problemOf(std::string_view bytes) {
  try {
    parseCsv(bytes, "t.csv");
  } catch (const IoError& e) {
    EXPECT_EQ(e.file(), "t.csv");
    return e.problem();
  }
  return {};
}

TEST(Csv, HeaderRowsCommentsAndBlankLines) {
  const CsvTable t = parseCsv("# made by hand\r\n time_s , \"Region\"\n\n0.5,2\r\n# note\n1e-3,-4\n", "t.csv");
  ASSERT_EQ(t.header, (std::vector<std::string>{"time_s", "Region"}));
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.line, (std::vector<std::size_t>{4, 6}));
  EXPECT_EQ(t.column("region"), 1);
  EXPECT_EQ(t.column("missing"), -1);
  EXPECT_EQ(t.number(0, 0), 0.5);
  EXPECT_EQ(t.number(1, 0), 1e-3);
  EXPECT_EQ(t.number(1, 1), -4.0);
}

TEST(Csv, ProblemsNameTheLineAndColumn) {
  EXPECT_EQ(problemOf("a,b\n1,2\n3\n"), "line 3: 1 fields, the header has 2");
  EXPECT_EQ(problemOf("# only a comment\n\n"), "no header line");
  const CsvTable t = parseCsv("a,b\n1,x\n2,inf\n", "t.csv");
  try {
    t.number(0, 1);
    ADD_FAILURE();
  } catch (const IoError& e) {
    EXPECT_EQ(e.problem(), "line 2: column 'b' is not a number: 'x'");
  }
  try {
    t.number(1, 1);
    ADD_FAILURE();
  } catch (const IoError& e) {
    EXPECT_EQ(e.problem(), "line 3: column 'b' is not finite");
  }
  EXPECT_THROW(readCsv("/nonexistent/t.csv"), IoError);
}

}  // namespace
}  // namespace arteria
