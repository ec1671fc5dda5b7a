// Running CHOLMOD's OpenMP regions on the calling thread, without their cost.
//
// CHOLMOD 3 (SuiteSparse 5.12, Debian 12) opens an OpenMP parallel region with an
// `if` clause for every supernode and every descendant update of its supernodal
// factorisation: about 5300 regions per factorisation of the FAST tangent. On one
// thread (the `if` false, or nesting disabled) libgomp still allocates, starts and
// frees a one-thread team for each, which cost ~25 % of the factorisation here.
//
// While a SerialOpenMp is alive on a thread outside any OpenMP parallel region (a
// program's main thread, or a std::thread), every parallel region that thread opens
// runs its body directly on it, as a one-thread team would, without the team: this
// library defines GOMP_parallel (the entry point GCC's code calls for `#pragma omp
// parallel`), which does so on such threads and otherwise forwards to libgomp's.
// The bodies see omp_get_thread_num() == 0 and omp_get_num_threads() == 1, and their
// work-sharing loops, barriers and reductions run orphaned, which OpenMP defines for
// one thread. Other threads, and the thread outside the scope, are unaffected. Inside
// an enclosing parallel region (a calibration build's worker) the regions go to
// libgomp as before (a nested one-thread team): there the body would take the
// enclosing team's thread number and size.
// Parallel-region nesting is also disabled on the thread for the scope
// (omp_set_max_active_levels(0)), so code compiled for the older GOMP_parallel_start
// entry points runs on one thread too.
#pragma once

namespace fastcal::linalg {

class SerialOpenMp {
 public:
  explicit SerialOpenMp(bool on = true);
  ~SerialOpenMp();
  SerialOpenMp(const SerialOpenMp&) = delete;
  SerialOpenMp& operator=(const SerialOpenMp&) = delete;
  // Whether the calling thread is inside a SerialOpenMp scope.
  static bool Active();
  // Parallel regions run directly on the calling thread inside a scope so far.
  static long DirectRegions();

 private:
  bool on_;
  int saved_levels_ = 0;
};

}  // namespace fastcal::linalg
