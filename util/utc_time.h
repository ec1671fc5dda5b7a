// The wall-clock time as text, for the provenance fields of the files and reports
// (a database's created_utc / finished_utc, the service's loaded_utc).
#pragma once

#include <string>

namespace fastcal::util {

// Now in UTC as ISO 8601 to the second, e.g. "2026-12-18T02:05:09Z" (thread-safe).
std::string UtcNow();

}  // namespace fastcal::util
