// Writes a small synthetic database for the CLI test of `fastcal serve`
// (tests/cli_serve_test.py): service_make_test_db OUT [STROKE_OFFSET_M [CREATED_UTC]].
#include "tests/service_test_util.h"

#include <cstdio>
#include <cstdlib>
#include <exception>

int main(int argc, char** argv) {
  if (argc < 2 || argc > 4) {
    std::fprintf(stderr, "usage: service_make_test_db OUT [STROKE_OFFSET_M [CREATED_UTC]]\n");
    return 2;
  }
  try {
    namespace fs = std::filesystem;
    fastcal::service::testing::DbVariant v;
    if (argc > 2) v.stroke_offset_m = std::atof(argv[2]);
    if (argc > 3) v.created_utc = argv[3];
    const fs::path out = fs::absolute(argv[1]);
    const std::string tmp = out.filename().string() + ".partial";
    const std::string written = fastcal::service::testing::WriteDb(out.parent_path(), tmp, v);
    fs::rename(written, out);  // atomic replacement of a served name
  } catch (const std::exception& e) {
    std::fprintf(stderr, "service_make_test_db: %s\n", e.what());
    return 1;
  }
  return 0;
}
