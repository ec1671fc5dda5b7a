// Large read-only file mappings and large anonymous buffers, released in slices.
//
// Both exist for the open of the full default database (docs/interpolation.md "What is
// in memory"): its stroke table (~0.8 GB) is mapped from the file instead of copied,
// and the tables computed at open (spline moments, S_G) live in anonymous mappings of
// their own. Releasing either with one munmap holds the process's memory-map lock for
// the whole teardown (tens of ms for ~1 GB), and every page fault of another thread (a
// query thread of the stroke service) waits for it. Here the pages are first dropped
// by madvise(MADV_DONTNEED) in slices of kReleaseSliceBytes (that takes the lock
// shared, so other threads' faults go on between and beside the slices), and the then
// empty range is unmapped.
#pragma once

#include <cstddef>
#include <memory>
#include <string>

namespace fastcal::database {

// The piece released per madvise call (32 MB: ~1-3 ms of page freeing each).
constexpr size_t kReleaseSliceBytes = size_t{32} << 20;

// Drops the pages of the page-aligned range [p, p + bytes) slice by slice
// (MADV_DONTNEED), then unmaps it. p may be null (no-op).
void UnmapInSlices(void* p, size_t bytes);

// A whole file mapped read-only (PROT_READ, MAP_SHARED). The mapping stays valid after
// the descriptor is closed. Contract: the file must not be truncated or rewritten in
// place while mapped (a read of a page past a truncated end is SIGBUS); every fastcal
// writer replaces a database by rename, which leaves a mapped file intact.
class FileMapping {
 public:
  // Maps the file open as `fd` (its current size). Throws std::runtime_error naming
  // `path` if it cannot be mapped (or is empty).
  static std::unique_ptr<FileMapping> Map(int fd, const std::string& path);
  ~FileMapping() { UnmapInSlices(data_, size_); }
  FileMapping(const FileMapping&) = delete;
  FileMapping& operator=(const FileMapping&) = delete;
  const unsigned char* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  FileMapping(unsigned char* data, size_t size) : data_(data), size_(size) {}
  unsigned char* data_;
  size_t size_;
};

// An uninitialised anonymous buffer of `bytes` (page-aligned, its own mapping; freed by
// UnmapInSlices). Empty (null) for 0 bytes. Throws std::bad_alloc if it cannot be mapped.
class PageBuffer {
 public:
  PageBuffer() = default;
  explicit PageBuffer(size_t bytes);
  ~PageBuffer() { UnmapInSlices(data_, mapped_); }
  PageBuffer(PageBuffer&& o) noexcept : data_(o.data_), bytes_(o.bytes_), mapped_(o.mapped_) { o.data_ = nullptr, o.bytes_ = o.mapped_ = 0; }
  PageBuffer& operator=(PageBuffer&& o) noexcept;
  PageBuffer(const PageBuffer&) = delete;
  PageBuffer& operator=(const PageBuffer&) = delete;
  template <class T>
  T* as() const {
    return static_cast<T*>(data_);
  }
  size_t bytes() const { return bytes_; }

 private:
  void* data_ = nullptr;
  size_t bytes_ = 0, mapped_ = 0;
};

}  // namespace fastcal::database
