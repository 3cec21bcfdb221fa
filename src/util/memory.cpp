#include "util/memory.hpp"

#include <cstdint>
#include <sys/mman.h>

namespace ironcal::app {

void populate_for_writing(const void* data, size_t bytes) {
#ifdef MADV_HUGEPAGE
  constexpr uintptr_t kPage = 4096;
  constexpr int kPopulateWrite = 23;  // MADV_POPULATE_WRITE
  if (bytes == 0) return;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(data) & ~(kPage - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes + kPage - 1) & ~(kPage - 1);
  madvise(reinterpret_cast<void*>(begin), end - begin, kPopulateWrite);  // refused on old kernels
#else
  (void)data, (void)bytes;
#endif
}

void prefer_huge_pages(const void* data, size_t bytes, bool populate) {
#ifdef MADV_HUGEPAGE
  constexpr uintptr_t kHuge = uintptr_t(2) << 20;
  if (bytes < 4 * kHuge) return;
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end <= begin) return;
  madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);  // advice only
  // One call instead of a fault per page (docs/performance.md).
  if (populate) populate_for_writing(data, bytes);
#else
  (void)data, (void)bytes, (void)populate;
#endif
}

}  // namespace ironcal::app
