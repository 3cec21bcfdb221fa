// Output safety: every file is written to a temporary sibling and renamed into place, so a
// failure never leaves a half-written output. "-" means standard output.
#pragma once

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <functional>
#include <string>
#include <string_view>

namespace ironcal::app {

/// Bad usage or unreadable input: exit status 2. The message is one line naming the file,
/// line and column (or the flag) at fault.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The data cannot support a calibration: exit status 3. The message says what motion is missing.
struct DegenerateData : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Writes `content` to `path` atomically (temporary file + rename), or to stdout for "-"; a
/// device or FIFO that exists at `path` (/dev/null) is written in place, not replaced.
/// Refuses to overwrite any of `inputs` (throws InputError). Throws InputError on I/O failure.
void write_file_atomic(const std::string& path, const std::string& content,
                       std::initializer_list<std::string> inputs = {});

/// Reads a whole file; throws InputError naming it when it cannot be read.
std::string read_file(const std::string& path);

/// A whole input file, mapped read-only where it is a regular file (no copy, no zeroed buffer),
/// read into memory otherwise. Same errors as read_file.
class InputFile {
 public:
  explicit InputFile(const std::string& path);
  ~InputFile();
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  std::string_view text() const { return mapped_ ? std::string_view(mapped_, size_) : std::string_view(copy_); }

 private:
  const char* mapped_ = nullptr;
  size_t size_ = 0;
  std::string copy_;
};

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

/// Runs `here` on this thread and `there` (when set) on a second one if the machine has two
/// cores, else after `here`; returns when both are done and rethrows what either threw. Callers
/// split work by size alone, so the result never depends on which of the two ran it.
void run_in_parallel(const std::function<void()>& here, const std::function<void()>& there);

}  // namespace ironcal::app
