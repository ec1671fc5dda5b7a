#include "util/csv_table.h"

#include <gtest/gtest.h>

#include <stdexcept>

namespace fastcal::util {
namespace {

TEST(UtilCsvTable, WritesTheHeaderAndOneCellPerColumn) {
  CsvTable t({"a", "b", "c"});
  t.NewRow().Set("c", "3").Set("a", 1);  // any order; b left empty
  t.NewRow().Set("b", std::string("x")).Set("a", -2L).Set("c", fmt::format("{:.2f}", 0.5));
  t.NewRow();
  EXPECT_EQ(t.num_rows(), 3);
  EXPECT_EQ(t.Text(), "a,b,c\n1,,3\n-2,x,0.50\n,,\n");
}

TEST(UtilCsvTable, RefusesUnknownRepeatedAndUnquotableCells) {
  CsvTable t({"a", "b"});
  EXPECT_THROW(t.Set("a", "1"), std::invalid_argument);  // no row yet
  t.NewRow().Set("a", "1");
  try {
    t.Set("nope", "1");
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no column 'nope'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(t.Set("a", "2"), std::invalid_argument);  // set twice
  EXPECT_THROW(t.Set("b", "1,2"), std::invalid_argument);
  EXPECT_THROW(t.Set("b", "say \"x\""), std::invalid_argument);
  EXPECT_EQ(t.Text(), "a,b\n1,\n");  // the refused cells left nothing behind
}

TEST(UtilCsvTable, RefusesBadColumns) {
  EXPECT_THROW(CsvTable({}), std::invalid_argument);
  EXPECT_THROW(CsvTable({"a", "a"}), std::invalid_argument);
  EXPECT_THROW(CsvTable({"a", ""}), std::invalid_argument);
  EXPECT_THROW(CsvTable({"a,b"}), std::invalid_argument);
}

TEST(UtilCsvTable, SplitsALineIntoItsCells) {
  using V = std::vector<std::string>;
  EXPECT_EQ(SplitCsvLine("a,b,c"), (V{"a", "b", "c"}));
  EXPECT_EQ(SplitCsvLine("a,,c"), (V{"a", "", "c"}));
  EXPECT_EQ(SplitCsvLine("a,b,"), (V{"a", "b", ""}));
  EXPECT_EQ(SplitCsvLine(",a"), (V{"", "a"}));
  EXPECT_EQ(SplitCsvLine("one"), (V{"one"}));
  EXPECT_EQ(SplitCsvLine(""), V{});
  // What CsvTable writes reads back cell for cell.
  CsvTable t({"x", "y", "z"});
  t.NewRow().Set("x", "1.5").Set("z", 7);
  const std::string text = t.Text();
  const std::string row = text.substr(text.find('\n') + 1, text.size() - text.find('\n') - 2);
  EXPECT_EQ(SplitCsvLine(row), (V{"1.5", "", "7"}));
}

}  // namespace
}  // namespace fastcal::util
