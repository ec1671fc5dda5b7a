// util/file.h: the streaming file hash equals the in-memory one (and the published
// SHA-256 test vector), across block boundaries; an unreadable path is an error naming it.
#include "util/file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <stdexcept>
#include <string>

namespace fs = std::filesystem;
using namespace fastcal;

TEST(UtilFile, Sha256FileHexEqualsTheInMemoryHash) {
  const fs::path dir = fs::temp_directory_path() / ("fastcal_util_file_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  // FIPS 180-2 test vector.
  util::WriteFileAtomically((dir / "abc").string(), "abc");
  EXPECT_EQ(util::Sha256FileHex((dir / "abc").string()), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  util::WriteFileAtomically((dir / "empty").string(), "");
  EXPECT_EQ(util::Sha256FileHex((dir / "empty").string()), util::Sha256Hex(""));
  // Larger than the 1 MiB block, not a multiple of it.
  std::string big(3 * (1 << 20) + 12345, '\0');
  for (size_t i = 0; i < big.size(); ++i) big[i] = static_cast<char>((i * 2654435761u) >> 13);
  util::WriteFileAtomically((dir / "big").string(), big);
  EXPECT_EQ(util::Sha256FileHex((dir / "big").string()), util::Sha256Hex(big));
  fs::remove_all(dir);
}

TEST(UtilFile, Sha256FileHexNamesAnUnreadablePath) {
  try {
    util::Sha256FileHex("/nonexistent/fastcal/x.h5");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/fastcal/x.h5: cannot open file"), std::string::npos) << e.what();
  }
}

TEST(UtilFile, ReadFileReturnsTheBytesWritten) {
  const fs::path dir = fs::temp_directory_path() / ("fastcal_util_read_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::string bytes(100000, '\0');
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 2654435761u) >> 13);  // NULs and CR/LF among them
  util::WriteFileAtomically((dir / "bin").string(), bytes);
  EXPECT_EQ(util::ReadFile((dir / "bin").string()), bytes);
  util::WriteFileAtomically((dir / "empty").string(), "");
  EXPECT_EQ(util::ReadFile((dir / "empty").string()), "");
  fs::remove_all(dir);
  try {
    util::ReadFile((dir / "bin").string());
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "bin").string() + ": cannot open file"), std::string::npos) << e.what();
  }
}
