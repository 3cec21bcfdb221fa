#include "io/files.hpp"

#include "util/errors.hpp"
#include "util/memory.hpp"

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

namespace ironcal::app {

namespace fs = std::filesystem;

namespace {

// The temporary file being written, for stop_removing_tmp: a stop signal (SIGINT, SIGTERM,
// SIGHUP) whose action ends the process would otherwise leave it beside the output.
constexpr int kStopSignals[] = {SIGINT, SIGTERM, SIGHUP};
constexpr size_t kSignalCount = sizeof kStopSignals / sizeof kStopSignals[0];
char g_tmp_path[4096];
volatile std::sig_atomic_t g_tmp_set = 0;
struct sigaction g_previous[kSignalCount];
std::mutex g_tmp_mutex;  // one temporary file registered at a time

/// Removes the temporary file, then ends the process as the signal would have (only
/// async-signal-safe calls: unlink, sigaction, raise).
void stop_removing_tmp(int sig) {
  if (g_tmp_set) ::unlink(g_tmp_path);
  for (size_t i = 0; i < kSignalCount; ++i)
    if (kStopSignals[i] == sig) ::sigaction(sig, &g_previous[i], nullptr);
  ::raise(sig);  // delivered with the default action once this handler returns
}

/// While alive, a stop signal removes `tmp` before it ends the process. Only signals whose
/// action is the default one are taken over: a program's own handler (`live` stops its loop
/// and writes its result) or an ignored signal stays as it is.
class TmpRemovedOnStop {
 public:
  explicit TmpRemovedOnStop(const std::string& tmp) : lock_(g_tmp_mutex) {
    if (tmp.size() >= sizeof g_tmp_path) return;  // longer than any path the kernel opens
    std::memcpy(g_tmp_path, tmp.c_str(), tmp.size() + 1);
    g_tmp_set = 1;
    for (size_t i = 0; i < kSignalCount; ++i) {
      struct sigaction current {};
      if (::sigaction(kStopSignals[i], nullptr, &current) != 0 || (current.sa_flags & SA_SIGINFO) ||
          current.sa_handler != SIG_DFL)
        continue;
      g_previous[i] = current;
      struct sigaction ours {};
      ours.sa_handler = stop_removing_tmp;
      sigfillset(&ours.sa_mask);  // no second signal inside the handler
      installed_[i] = ::sigaction(kStopSignals[i], &ours, nullptr) == 0;
    }
  }
  ~TmpRemovedOnStop() {
    for (size_t i = 0; i < kSignalCount; ++i)
      if (installed_[i]) ::sigaction(kStopSignals[i], &g_previous[i], nullptr);
    g_tmp_set = 0;
  }
  TmpRemovedOnStop(const TmpRemovedOnStop&) = delete;
  TmpRemovedOnStop& operator=(const TmpRemovedOnStop&) = delete;

 private:
  std::lock_guard<std::mutex> lock_;
  bool installed_[kSignalCount] = {};
};

}  // namespace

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
  const TmpRemovedOnStop guard(tmp);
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

InputFile::InputFile(const std::string& path, bool populate) {
  struct stat st {};
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd >= 0 && ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
    // MAP_POPULATE: the parse reads every page, and mapping them in one call costs less than a
    // page fault per 4 KB (docs/performance.md).
    void* p = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ, MAP_PRIVATE | (populate ? MAP_POPULATE : 0), fd, 0);
    if (p != MAP_FAILED) {
      ::madvise(p, static_cast<size_t>(st.st_size), MADV_SEQUENTIAL);
      mapped_ = static_cast<const char*>(p);
      size_ = static_cast<size_t>(st.st_size);
    }
  }
  if (fd >= 0) ::close(fd);
  if (!mapped_) copy_ = read_file(path);  // pipes, empty files, or mmap refused: its messages
}

void InputFile::populate() const {
  if (mapped_) populate_for_reading(mapped_, size_);
}

InputFile::~InputFile() {
  if (mapped_) ::munmap(const_cast<char*>(mapped_), size_);
}

}  // namespace ironcal::app
