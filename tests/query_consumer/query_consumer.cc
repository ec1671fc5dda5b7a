// A controller's program built against the lean query target alone: opens a database and
// prints the strokes of one query as CSV (`id,stroke_m`, 17 significant digits), the same
// table `fastcal query` writes. Exit 0 on an answer with status ok, 3 on a refusal, 1 on an
// error (message on stderr, after the program's name): the codes of `fastcal query`
// (docs/formats.md).
// Built twice: as query_consumer in the fastcal build (linked to fastcal_query), and as
// downstream_query by tests/downstream against an installed package (fastcal::query).
//
// Usage: query_consumer DB AZIMUTH_DEG ZENITH_DEG TEMPERATURE_C
#include "interp/interpolator.h"

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s DB AZIMUTH_DEG ZENITH_DEG TEMPERATURE_C\n", argv[0]);
    return 1;
  }
  try {
    const auto ip = fastcal::interp::Interpolator::Open(argv[1]);
    const fastcal::interp::QueryResult r =
        ip->Query(std::stod(argv[2]), std::stod(argv[3]), std::stod(argv[4]), fastcal::interp::Method::kImproved);
    if (!r.ok()) {
      std::fprintf(stderr, "refused: %s: %s\n", fastcal::interp::QueryStatusName(r.status), r.message.c_str());
      return 3;
    }
    const auto& ids = ip->header().actuator_ids;
    std::printf("id,stroke_m\n");
    for (int a = 0; a < ip->num_actuators(); ++a) std::printf("%s,%.17g\n", ids[a].c_str(), r.strokes_m[a]);
    return 0;
  } catch (const std::exception& e) {
    const std::string program = argv[0];
    std::fprintf(stderr, "%s: %s\n", program.substr(program.find_last_of('/') + 1).c_str(), e.what());
    return 1;
  }
}
