#include "database/mapped_memory.h"

#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <new>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

namespace {

size_t PageSize() {
  static const size_t page = [] {
    const long p = ::sysconf(_SC_PAGESIZE);
    return p > 0 ? static_cast<size_t>(p) : size_t{4096};
  }();
  return page;
}

size_t RoundUpToPage(size_t bytes) {
  const size_t page = PageSize();
  return (bytes + page - 1) / page * page;
}

}  // namespace

void UnmapInSlices(void* p, size_t bytes) {
  if (!p || bytes == 0) return;
  auto* c = static_cast<unsigned char*>(p);
  const size_t n = RoundUpToPage(bytes);
  for (size_t at = 0; at < n; at += kReleaseSliceBytes) ::madvise(c + at, std::min(kReleaseSliceBytes, n - at), MADV_DONTNEED);
  ::munmap(p, n);
}

std::unique_ptr<FileMapping> FileMapping::Map(int fd, const std::string& path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) throw std::runtime_error(fmt::format("{}: cannot stat the file to map it: {}", path, std::strerror(errno)));
  if (st.st_size <= 0) throw std::runtime_error(fmt::format("{}: cannot map an empty file", path));
  const size_t size = static_cast<size_t>(st.st_size);
  void* p = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  if (p == MAP_FAILED) throw std::runtime_error(fmt::format("{}: cannot map the file read-only: {}", path, std::strerror(errno)));
  return std::unique_ptr<FileMapping>(new FileMapping(static_cast<unsigned char*>(p), size));
}

PageBuffer::PageBuffer(size_t bytes) : bytes_(bytes) {
  if (bytes == 0) return;
  mapped_ = RoundUpToPage(bytes);
  void* p = ::mmap(nullptr, mapped_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) throw std::bad_alloc();
  data_ = p;
}

PageBuffer& PageBuffer::operator=(PageBuffer&& o) noexcept {
  if (this != &o) {
    UnmapInSlices(data_, mapped_);
    data_ = o.data_, bytes_ = o.bytes_, mapped_ = o.mapped_;
    o.data_ = nullptr, o.bytes_ = o.mapped_ = 0;
  }
  return *this;
}

}  // namespace fastcal::database
