#include "util/csv_table.h"

#include <sstream>
#include <stdexcept>

namespace fastcal::util {

namespace {

bool NeedsQuoting(const std::string& s) { return s.find_first_of(",\"\n\r") != std::string::npos; }

}  // namespace

CsvTable::CsvTable(std::vector<std::string> columns) : columns_(std::move(columns)) {
  if (columns_.empty()) throw std::invalid_argument("CsvTable: no columns");
  for (size_t k = 0; k < columns_.size(); ++k) {
    const std::string& c = columns_[k];
    if (c.empty() || NeedsQuoting(c)) throw std::invalid_argument(fmt::format("CsvTable: column {} '{}' is not a plain name", k, c));
    if (!index_.emplace(c, static_cast<int>(k)).second) throw std::invalid_argument(fmt::format("CsvTable: column '{}' is repeated", c));
  }
}

CsvTable& CsvTable::NewRow() {
  rows_.emplace_back(columns_.size());
  set_.emplace_back(columns_.size(), false);
  return *this;
}

CsvTable& CsvTable::Set(const std::string& column, std::string text) {
  const auto it = index_.find(column);
  if (it == index_.end()) throw std::invalid_argument(fmt::format("CsvTable: no column '{}'", column));
  if (rows_.empty()) throw std::invalid_argument(fmt::format("CsvTable: column '{}' set before NewRow()", column));
  if (set_.back()[it->second])
    throw std::invalid_argument(fmt::format("CsvTable: column '{}' set twice in row {}", column, rows_.size() - 1));
  if (NeedsQuoting(text))
    throw std::invalid_argument(fmt::format("CsvTable: the cell '{}' of column '{}' would need quoting", text, column));
  rows_.back()[it->second] = std::move(text);
  set_.back()[it->second] = true;
  return *this;
}

std::string CsvTable::Text() const {
  std::string out;
  auto line = [&out](const std::vector<std::string>& cells) {
    for (size_t k = 0; k < cells.size(); ++k) {
      if (k) out += ',';
      out += cells[k];
    }
    out += '\n';
  };
  line(columns_);
  for (const auto& r : rows_) line(r);
  return out;
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

}  // namespace fastcal::util
