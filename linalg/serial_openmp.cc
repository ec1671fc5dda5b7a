#include "linalg/serial_openmp.h"

#include <dlfcn.h>
#include <omp.h>

#include <cstdio>
#include <cstdlib>

namespace fastcal::linalg {
namespace {

thread_local int serial_depth = 0;
thread_local long direct_regions = 0;

using GompParallelFn = void (*)(void (*)(void*), void*, unsigned, unsigned);

GompParallelFn RealGompParallel() {
  static const GompParallelFn real = [] {
    auto f = reinterpret_cast<GompParallelFn>(dlsym(RTLD_NEXT, "GOMP_parallel"));
    if (!f) {
      std::fprintf(stderr, "fastcal: libgomp's GOMP_parallel not found (%s)\n", dlerror());
      std::abort();
    }
    return f;
  }();
  return real;
}

}  // namespace

SerialOpenMp::SerialOpenMp(bool on) : on_(on) {
  if (!on_) return;
  saved_levels_ = omp_get_max_active_levels();
  omp_set_max_active_levels(0);
  ++serial_depth;
}

SerialOpenMp::~SerialOpenMp() {
  if (!on_) return;
  --serial_depth;
  omp_set_max_active_levels(saved_levels_);
}

bool SerialOpenMp::Active() { return serial_depth > 0; }

long SerialOpenMp::DirectRegions() { return direct_regions; }

}  // namespace fastcal::linalg

// GCC's entry point for `#pragma omp parallel` (libgomp ABI GOMP_4.0): fn(data) on
// num_threads threads (0: the default). Inside a SerialOpenMp scope, the body runs
// here on the calling thread; elsewhere libgomp's own runs it.
extern "C" void GOMP_parallel(void (*fn)(void*), void* data, unsigned num_threads, unsigned flags) {
  // Only outside every parallel region: inside one, the body would see the enclosing
  // team's thread number and size, and its work-sharing loops would run only this
  // thread's share. libgomp's one-thread nested team is correct there.
  if (fastcal::linalg::serial_depth > 0 && omp_get_level() == 0) {
    ++fastcal::linalg::direct_regions;
    fn(data);
    return;
  }
  fastcal::linalg::RealGompParallel()(fn, data, num_threads, flags);
}
