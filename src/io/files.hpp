// Output safety: every file is written to a temporary sibling and renamed into place, so a
// failure, or a stop signal (SIGINT, SIGTERM, SIGHUP), never leaves a half-written output or the
// temporary file. "-" means standard output.
#pragma once

#include <cstddef>
#include <initializer_list>
#include <string>
#include <vector>
#include <string_view>

namespace ironcal::app {

/// Writes `content` to `path` atomically (temporary file + rename), or to stdout for "-"; a
/// device or FIFO that exists at `path` (/dev/null) is written in place, not replaced.
/// Refuses to overwrite any of `inputs` (throws InputError). Throws InputError on I/O failure.
void write_file_atomic(const std::string& path, const std::string& content,
                       std::initializer_list<std::string> inputs = {});
void write_file_atomic(const std::string& path, const std::string& content, const std::vector<std::string>& inputs);

/// Reads a whole file; throws InputError naming it when it cannot be read.
std::string read_file(const std::string& path);

/// A whole input file, mapped read-only where it is a regular file (no copy, no zeroed buffer),
/// read into memory otherwise. Same errors as read_file. With `populate` its pages are faulted
/// in at once; without, a reader that goes through it once faults them in as it goes
/// (MappedReadWindow, util/memory.hpp) or calls populate().
class InputFile {
 public:
  explicit InputFile(const std::string& path, bool populate = true);
  bool mapped() const { return mapped_ != nullptr; }
  void populate() const;
  ~InputFile();
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  std::string_view text() const { return mapped_ ? std::string_view(mapped_, size_) : std::string_view(copy_); }

 private:
  const char* mapped_ = nullptr;
  size_t size_ = 0;
  std::string copy_;
};

}  // namespace ironcal::app
