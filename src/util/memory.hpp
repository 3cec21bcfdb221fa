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
