#include "util/install_dirs.h"

#include <filesystem>
#include <system_error>

namespace fastcal::util {

std::string ProgramPath() {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

std::string DataDir() {
  const std::string program = ProgramPath();
  if (program.empty()) return "share/fastcal";
  return (std::filesystem::path(program).parent_path().parent_path() / "share" / "fastcal").lexically_normal().string();
}

}  // namespace fastcal::util
