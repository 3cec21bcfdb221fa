// Page hints for buffers of million-sample logs: huge pages and faulting in ahead of a fill
// (docs/performance.md). All are advice: without them the results are the same.
#pragma once

#include <algorithm>
#include <cstddef>

namespace ironcal::app {

/// Asks the kernel to back a large, not yet touched buffer with 2 MB pages: a million-sample
/// log would otherwise take one page fault per 4 KB, which costs more than parsing it
/// (docs/performance.md). With `populate` the pages are faulted in at once, for a buffer that
/// will be filled. A no-op for small buffers and where unsupported.
void prefer_huge_pages(const void* data, size_t bytes, bool populate = false);

/// Faults in the pages of [data, data + bytes) in one call (MADV_POPULATE_WRITE, Linux ≥ 5.14),
/// for a range about to be written; contents are unchanged. A no-op where unsupported.
void populate_for_writing(const void* data, size_t bytes);

/// Faults in the pages of a mapped file's [data, data + bytes) in one call (MADV_POPULATE_READ).
void populate_for_reading(const void* data, size_t bytes);

/// Drops the whole pages of a mapped file's [data, data + bytes) from the process's memory; the
/// page cache keeps them and a later read faults them in again. Only for read-only file mappings
/// (anonymous memory would read back as zeros).
void release_mapped_pages(const void* data, size_t bytes);

/// Gives the whole 2 MB pages inside [data, data + bytes) of a buffer that will not be read
/// again back to the kernel (they would read as zeros), so that a buffer being filled next takes
/// pages just freed rather than never-touched ones, which cost far more here (docs/performance.md).
void discard_huge_pages(const void* data, size_t bytes);

/// A sequential reader of a mapped file: faults in the text `step` bytes ahead of the reader in
/// one call and releases what it has read, so a file of any size costs about 2 steps of memory,
/// not its size. Inactive (every call a no-op) for text that is not a file mapping.
class MappedReadWindow {
 public:
  MappedReadWindow(const char* begin, const char* end, bool active, size_t step = size_t(2) << 20)
      : begin_(begin), end_(end), next_(begin), step_(step), active_(active) {}
  /// The reader is at p (begin <= p <= end).
  void operator()(const char* p) {
    if (!active_ || p < next_) return;
    if (static_cast<size_t>(p - begin_) > step_) {
      release_mapped_pages(begin_, static_cast<size_t>(p - step_ - begin_));
      begin_ = p - step_;
    }
    const size_t ahead = std::min(static_cast<size_t>(end_ - p), 2 * step_);
    populate_for_reading(p, ahead);
    active_ = ahead == 2 * step_;  // the rest is in
    next_ = p + step_;
  }

 private:
  const char* begin_;
  const char* end_;
  const char* next_;
  size_t step_;
  bool active_;
};

/// Keeps the next `ahead_bytes` of a vector's reserved storage faulted in while it fills, so a
/// buffer whose final size is only estimated pays one call per step, not a fault per 4 KB page,
/// and no more than one step beyond what it uses.
template <class Vector> class FillAhead {
 public:
  explicit FillAhead(size_t ahead_bytes = size_t(16) << 20) : step_(ahead_bytes / sizeof(typename Vector::value_type)) {}
  void operator()(const Vector& v) {
    if (v.size() < ready_ || ready_ >= v.capacity()) return;
    const size_t from = std::max(ready_, v.size());
    ready_ = std::min(v.capacity(), from + step_);
    populate_for_writing(v.data() + from, (ready_ - from) * sizeof(typename Vector::value_type));
  }

 private:
  size_t step_, ready_ = 0;
};

/// v.reserve(n), then prefer_huge_pages on the new storage (populated when `will_fill`).
template <class Vector> void reserve_huge(Vector& v, size_t n, bool will_fill = false) {
  if (n <= v.capacity()) return;
  v.reserve(n);
  prefer_huge_pages(v.data(), n * sizeof(typename Vector::value_type), will_fill);
}

}  // namespace ironcal::app
