#include "util/parse.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::util {

namespace {

std::string Trimmed(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::string InText(const std::string& text) { return text.empty() ? "" : fmt::format(" (in '{}')", text); }

}  // namespace

double ParseDouble(const std::string& flag_name, const std::string& item, const std::string& text) {
  const std::string t = Trimmed(item);
  if (t.empty()) throw std::runtime_error(fmt::format("{}: an empty item is not a number{}", flag_name, InText(text)));
  size_t used = 0;
  double x = NAN;
  try {
    x = std::stod(t, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != t.size() || !std::isfinite(x))
    throw std::runtime_error(fmt::format("{}: '{}' is not a finite number{}", flag_name, t, InText(text)));
  return x;
}

std::vector<double> ParseDoubleList(const std::string& flag_name, const std::string& text) {
  if (Trimmed(text).empty()) throw std::runtime_error(fmt::format("{}: no values (give a comma list of numbers)", flag_name));
  std::vector<double> v;
  for (size_t p = 0;;) {
    const size_t q = text.find(',', p);
    v.push_back(ParseDouble(flag_name, text.substr(p, q == std::string::npos ? std::string::npos : q - p), text));
    if (q == std::string::npos) break;
    p = q + 1;
  }
  return v;
}

}  // namespace fastcal::util
