// A program's HDF5 exit (issue 17, disk full).
#pragma once

namespace fastcal::database {

// For a program's main(), before any other HDF5 use: HDF5 is not terminated at exit.
// A file whose close failed (a full disk) stays half-closed in HDF5 1.10's id table,
// and its termination at exit crashed on it (SIGSEGV in H5F__close_cb, exit 139); the
// database code closes every file it opens itself (and reports a failed close), so
// nothing is lost by skipping the termination.
void SkipHdf5TerminationAtExit();

}  // namespace fastcal::database
