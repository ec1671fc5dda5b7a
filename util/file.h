// Small file helpers shared by every library: atomic output, whole-file reads, SHA-256.
#pragma once

#include <string>

namespace fastcal::util {

// Writes `content` to `path` atomically: a temporary file in the same directory,
// flushed and fsync'ed, then renamed over the target. On any failure (unwritable
// directory, full disk) the target is untouched and std::runtime_error names the path.
void WriteFileAtomically(const std::string& path, const std::string& content);

// The whole content of the file `path`, byte for byte (binary mode). Throws
// std::runtime_error naming the path if it cannot be opened or read.
std::string ReadFile(const std::string& path);

// sha256 of a byte string, lower-case hex (64 characters).
std::string Sha256Hex(const std::string& bytes);
// sha256 of a file's bytes, lower-case hex, read in 1 MiB blocks (constant memory: a
// 0.8 GB database is hashed without being held). Throws std::runtime_error naming the
// path if it cannot be opened or read.
std::string Sha256FileHex(const std::string& path);

}  // namespace fastcal::util
