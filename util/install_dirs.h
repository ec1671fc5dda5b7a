// Where an installed (or built) fastcal finds its data: the bundled model and the
// scripts it runs. Never a path compiled in from the source tree (docs/install.md).
//
// The layout is the install prefix's: <prefix>/bin/fastcal and <prefix>/share/fastcal/
// {models/fast, scripts}. The build tree stages the same data in <build>/share/fastcal,
// one level above every program (<build>/app/fastcal, <build>/tests/<test>), so the
// rule is the same in both: <directory of the running program>/../share/fastcal.
#pragma once

#include <string>

namespace fastcal::util {

// The absolute path of the running program (/proc/self/exe); empty if it cannot be read.
std::string ProgramPath();

// <directory of the running program>/../share/fastcal, normalised (it may not exist).
std::string DataDir();

}  // namespace fastcal::util
