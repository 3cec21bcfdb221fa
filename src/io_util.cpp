#include "io_util.hpp"

#include <cerrno>
#include <exception>
#include <system_error>
#include <thread>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <cstdint>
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
  // One call instead of a fault per page (144 MB: 76 ms against 181 ms on this VM).
  if (populate) populate_for_writing(data, bytes);
#else
  (void)data, (void)bytes, (void)populate;
#endif
}

void run_in_parallel(const std::function<void()>& here, const std::function<void()>& there) {
  if (!there) return here();
  std::exception_ptr failed;
  std::thread second;
  if (std::thread::hardware_concurrency() >= 2) {
    try {
      second = std::thread([&] {
        try {
          there();
        } catch (...) {
          failed = std::current_exception();
        }
      });
    } catch (const std::system_error&) {  // no thread to be had: run it here
    }
  }
  std::exception_ptr failed_here;
  try {
    here();
  } catch (...) {
    failed_here = std::current_exception();
  }
  if (second.joinable()) {
    second.join();
  } else {
    try {
      there();
    } catch (...) {
      failed = std::current_exception();
    }
  }
  if (failed_here) std::rethrow_exception(failed_here);
  if (failed) std::rethrow_exception(failed);
}

}  // namespace ironcal::app
