#include "util/memory.hpp"

#include <cstdint>
#include <sys/mman.h>

namespace ironcal::app {

namespace {
constexpr uintptr_t kMemoryPage = 4096;

/// madvise over the pages that [data, data + bytes) touches; refused advice (old kernels) is ignored.
void advise_pages(const void* data, size_t bytes, int advice) {
#ifdef MADV_HUGEPAGE  // Linux
  if (bytes == 0) return;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(data) & ~(kMemoryPage - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes + kMemoryPage - 1) & ~(kMemoryPage - 1);
  madvise(reinterpret_cast<void*>(begin), end - begin, advice);
#else
  (void)data, (void)bytes, (void)advice;
#endif
}
}  // namespace

void populate_for_writing(const void* data, size_t bytes) {
  constexpr int kPopulateWrite = 23;  // MADV_POPULATE_WRITE (Linux 5.14)
  advise_pages(data, bytes, kPopulateWrite);
}

void populate_for_reading(const void* data, size_t bytes) {
  constexpr int kPopulateRead = 22;  // MADV_POPULATE_READ (Linux 5.14)
  advise_pages(data, bytes, kPopulateRead);
}

void release_mapped_pages(const void* data, size_t bytes) {
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kMemoryPage - 1) & ~(kMemoryPage - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kMemoryPage - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

void discard_huge_pages(const void* data, size_t bytes) {
  constexpr uintptr_t kHuge = uintptr_t(2) << 20;
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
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
