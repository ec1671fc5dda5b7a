#include "models/csv.h"
#include "util/csv_table.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::models {

namespace {

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
  return s;
}

}  // namespace

CsvTable CsvTable::Read(const std::string& path, const std::vector<std::string>& expected) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open file", path));
  CsvTable t;
  t.path = path;
  std::string line;
  int lineno = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (lineno == 1 && line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
    if (line.empty()) continue;
    auto cells = util::SplitCsvLine(line);
    if (!have_header) {
      if (cells != expected)
        throw std::runtime_error(fmt::format("{}: line {}: header is '{}', expected '{}'", path, lineno, line, Join(expected)));
      t.header = cells;
      have_header = true;
      continue;
    }
    if (cells.size() != expected.size())
      throw std::runtime_error(
          fmt::format("{}: line {}: {} columns, expected {} ({})", path, lineno, cells.size(), expected.size(), Join(expected)));
    t.rows.push_back(std::move(cells));
    t.line.push_back(lineno);
  }
  if (!have_header) throw std::runtime_error(fmt::format("{}: empty file (expected header '{}')", path, Join(expected)));
  return t;
}

double CsvTable::Number(size_t row, size_t col) const {
  const std::string& s = rows[row][col];
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v))
    throw std::runtime_error(fmt::format("{}: line {}: column '{}' is '{}', not a finite number", path, line[row], header[col], s));
  return v;
}

std::string ExactDouble(double v) { return fmt::format("{:.17g}", v); }

}  // namespace fastcal::models
