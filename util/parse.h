// Parsing of numbers given on the command line (or in any text a user writes).
#pragma once

#include <string>
#include <vector>

namespace fastcal::util {

// One finite number. `item` may be surrounded by spaces or tabs; anything else that
// std::stod does not consume is refused. Throws std::runtime_error naming
// `flag_name` and the item (and the whole `text` it came from, if given).
double ParseDouble(const std::string& flag_name, const std::string& item, const std::string& text = "");

// A comma list of finite numbers ("5,10,15", spaces around the items allowed).
// Refuses an empty text, an empty item ("1,,2", "1,2,", ",1"), an item that is not a
// number ("1,x") and a non-finite one ("nan", "inf"); std::runtime_error with a
// message naming `flag_name`, the item and the text. Never returns an empty vector.
std::vector<double> ParseDoubleList(const std::string& flag_name, const std::string& text);

}  // namespace fastcal::util
