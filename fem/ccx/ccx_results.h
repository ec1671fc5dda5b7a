// Running CalculiX (ccx) on a deck written by WriteCcxDeck and reading its results.
// Part of the independent FE cross-check (docs/calculix.md); nothing here knows about
// the FAST model, HDF5 or the command line.
#pragma once

#include "fem/structure.h"

#include <string>
#include <vector>

namespace fastcal::ccx {

using fem::LoadCase;
using fem::State;
using fem::Structure;
using fem::Vec3;

// The last "displacements (vx,vy,vz) for set ... and time ..." table of a ccx .dat
// file (written by *NODE PRINT, U), by deck node number.
struct CcxDisplacements {
  double time = 0;            // step time of the table
  std::vector<Vec3> u_m;      // index = deck node - 1 [m]; zero where absent
  std::vector<bool> present;  // whether the table lists that node
  int num_tables = 0;         // tables found in the file
};

// Reads `dat_path`. `expected_nodes` > 0 requires deck nodes 1..expected_nodes all to
// be present. Throws std::runtime_error naming the file (and line) when the file is
// missing, holds no displacement table, has a garbled row or lacks a node. Note
// that ccx prints 7 significant digits (E13.6): the values carry a relative
// round-off of 5e-7.
CcxDisplacements ReadCcxDisplacements(const std::string& dat_path, int expected_nodes = 0);

// The free-DOF displacement vector of `s` (a State) from ccx's displacements of
// deck nodes 1..s.nodes.size() (structure node k = deck node k+1). Rotations are 0.
State StateFromCcx(const Structure& s, const CcxDisplacements& d);

struct CcxRunOptions {
  std::string ccx_path = "ccx";  // the executable
  std::string directory;         // where DECK.inp is and the results go
  std::string job = "deck";      // DECK, without .inp
  int threads = 2;               // OMP_NUM_THREADS for ccx
  bool Check(std::string* why) const;
};

struct CcxRunSummary {
  bool ok = false;         // exit status 0, "Job finished" in the log and a .dat file
  int exit_status = -1;    // ccx's exit status (-1: it could not be run)
  double wall_time_s = 0;  // of the whole ccx process
  std::string log_path;    // ccx's stdout and stderr
  std::string dat_path;
  std::string message;  // why not ok
  std::string BriefReport() const;
};

// Runs `ccx -i JOB` in `directory` (util::RunProgram, no shell; ccx_path is searched
// in PATH when it has no '/'; OMP_NUM_THREADS set), writing its output to JOB.log
// there; removes an old JOB.dat first. Never throws for a failing or missing ccx: the
// summary says why (exit_status -1 when it could not be run or was killed).
CcxRunSummary RunCcx(const CcxRunOptions& options);

}  // namespace fastcal::ccx
