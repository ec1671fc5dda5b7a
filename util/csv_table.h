// A CSV table with named columns: the header is written from the names, and every row
// has exactly one cell per column (unset cells are empty), so no format string has to
// count its commas. Cells are text formatted by the caller (the format of a number is
// part of a table's contract); Set(column, value) formats integers and strings as
// fmt's "{}". No quoting: a cell must not contain a comma, quote or newline.
#pragma once

#include <fmt/format.h>

#include <string>
#include <type_traits>
#include <unordered_map>
#include <vector>

namespace fastcal::util {

class CsvTable {
 public:
  // Throws std::invalid_argument for no columns, an empty or repeated name, or a name
  // that would need quoting.
  explicit CsvTable(std::vector<std::string> columns);

  const std::vector<std::string>& columns() const { return columns_; }
  int num_rows() const { return static_cast<int>(rows_.size()); }

  // Starts a new row (all cells empty).
  CsvTable& NewRow();
  // Sets a cell of the current row. Throws std::invalid_argument naming the column if
  // it is unknown, already set in this row, or no row was started, or if the text
  // has a comma, quote or newline.
  CsvTable& Set(const std::string& column, std::string text);
  CsvTable& Set(const std::string& column, const char* text) { return Set(column, std::string(text)); }
  template <typename T, typename = std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>>>
  CsvTable& Set(const std::string& column, T value) {
    return Set(column, fmt::format("{}", value));
  }
  CsvTable& Set(const std::string& column, bool) = delete;    // say what a flag is written as: Set(c, b ? 1 : 0)
  CsvTable& Set(const std::string& column, double) = delete;  // format it: Set(c, fmt::format("{:.6f}", x))

  // The header line and every row, each ended by '\n'.
  std::string Text() const;

 private:
  std::vector<std::string> columns_;
  std::unordered_map<std::string, int> index_;
  std::vector<std::vector<std::string>> rows_;
  std::vector<std::vector<bool>> set_;
};

// The cells of one line of such a table (no quoting, as above): split at every comma; a
// trailing comma gives a last empty cell, an empty line no cell.
std::vector<std::string> SplitCsvLine(const std::string& line);

}  // namespace fastcal::util
