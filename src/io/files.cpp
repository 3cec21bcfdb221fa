#include "io/files.hpp"

#include "util/errors.hpp"
#include "util/memory.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

namespace ironcal::app {

namespace fs = std::filesystem;

static bool same_file(const std::string& a, const std::string& b) {
  std::error_code ec;
  return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec);
}

void write_file_atomic(const std::string& path, const std::string& content,
                       std::initializer_list<std::string> inputs) {
  if (path == "-") {
    std::cout << content << std::flush;
    return;
  }
  if (path.empty()) throw InputError("output path is empty");
  for (const auto& in : inputs)
    if (in == path || same_file(in, path)) throw InputError(path + ": refusing to overwrite an input file");
  std::error_code kind_ec;
  const fs::file_status kind = fs::status(path, kind_ec);
  if (!kind_ec && fs::exists(kind) && !fs::is_regular_file(kind) && !fs::is_directory(kind)) {
    // A device or FIFO (/dev/null, /dev/stdout): renaming a file over it would replace it.
    std::ofstream out(path, std::ios::binary);
    if (!(out << content) || !out.flush()) throw InputError(path + ": write failed");
    return;
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path + ": cannot write (" + std::strerror(errno) + ")");
    out << content;
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      throw InputError(path + ": write failed");
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw InputError(path + ": cannot rename into place (" + ec.message() + ")");
  }
}

void write_file_atomic(const std::string& path, const std::string& content, const std::vector<std::string>& inputs) {
  for (const auto& in : inputs)
    if (path != "-" && (in == path || same_file(in, path))) throw InputError(path + ": refusing to overwrite an input file");
  write_file_atomic(path, content);
}

std::string read_file(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(path + ": is a directory, not a file");
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw InputError(path + ": cannot open (" + std::strerror(errno) + ")");
  const std::streamoff size = in.tellg();
  if (size < 0) throw InputError(path + ": cannot read its size");
  std::string text;
  text.reserve(static_cast<size_t>(size));
  prefer_huge_pages(text.data(), static_cast<size_t>(size));
  text.resize(static_cast<size_t>(size));  // one sized read: no stream copy
  in.seekg(0);
  if (size > 0 && !in.read(text.data(), size)) throw InputError(path + ": read failed");
  return text;
}

InputFile::InputFile(const std::string& path) {
  struct stat st {};
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd >= 0 && ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
    // MAP_POPULATE: the parse reads every page, and mapping them in one call costs less than a
    // page fault per 4 KB (docs/performance.md).
    void* p = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
    if (p != MAP_FAILED) {
      ::madvise(p, static_cast<size_t>(st.st_size), MADV_SEQUENTIAL);
      mapped_ = static_cast<const char*>(p);
      size_ = static_cast<size_t>(st.st_size);
    }
  }
  if (fd >= 0) ::close(fd);
  if (!mapped_) copy_ = read_file(path);  // pipes, empty files, or mmap refused: its messages
}

InputFile::~InputFile() {
  if (mapped_) ::munmap(const_cast<char*>(mapped_), size_);
}

}  // namespace ironcal::app
