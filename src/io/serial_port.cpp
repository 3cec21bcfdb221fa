#include "io/serial_port.hpp"

#include "util/errors.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <termios.h>
#include <unistd.h>
#include <utility>

namespace ironcal::app {

namespace {

constexpr std::pair<int, speed_t> kBauds[] = {
    {9600, B9600},     {19200, B19200},   {38400, B38400},   {57600, B57600},   {115200, B115200},
    {230400, B230400}, {460800, B460800}, {500000, B500000}, {576000, B576000}, {921600, B921600},
};

std::optional<speed_t> baud_constant(int baud) {
  for (const auto& [rate, constant] : kBauds)
    if (rate == baud) return constant;
  return std::nullopt;
}

std::string supported_list() {
  std::string out;
  for (const auto& b : kBauds) out += (out.empty() ? "" : ", ") + std::to_string(b.first);
  return out;
}

// Raw 8N1, no flow control, blocking reads of whatever has arrived.
void make_raw(int fd, speed_t speed, const std::string& path) {
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) throw InputError(path + ": cannot read the serial settings: " + std::strerror(errno));
  cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  if (cfsetispeed(&tio, speed) != 0 || cfsetospeed(&tio, speed) != 0 || tcsetattr(fd, TCSANOW, &tio) != 0)
    throw InputError(path + ": cannot set the serial port: " + std::strerror(errno));
}

}  // namespace

bool is_supported_baud(int baud) { return baud_constant(baud).has_value(); }

LiveInput::LiveInput(const std::string& path, int baud) : path_(path == "-" ? "stdin" : path) {
  const std::optional<speed_t> speed = baud_constant(baud);
  if (!speed) throw InputError("--baud: " + std::to_string(baud) + " is not a serial rate (" + supported_list() + ")");
  if (path == "-") {
    fd_ = STDIN_FILENO;
  } else {
    fd_ = ::open(path.c_str(), O_RDONLY | O_NOCTTY | O_CLOEXEC);
    if (fd_ < 0) throw InputError(path + ": cannot open: " + std::strerror(errno));
    owned_ = true;
  }
  // A terminal is a serial line (or a pseudo-terminal standing in for one); standard input
  // that is the user's own terminal is left as the user set it.
  if (path != "-" && ::isatty(fd_)) {
    make_raw(fd_, *speed, path);
    serial_ = true;
  }
}

LiveInput::~LiveInput() {
  if (owned_) ::close(fd_);
}

std::optional<std::string> LiveInput::next_line() {
  for (;;) {
    const size_t nl = buffer_.find('\n', start_);
    if (nl != std::string::npos) {
      std::string line = buffer_.substr(start_, nl - start_);
      start_ = nl + 1;
      return line;
    }
    if (eof_) {
      if (start_ >= buffer_.size()) return std::nullopt;
      std::string line = buffer_.substr(start_);
      start_ = buffer_.size();
      return line;
    }
    buffer_.erase(0, start_);
    start_ = 0;
    char chunk[4096];
    const ssize_t n = ::read(fd_, chunk, sizeof chunk);
    if (n > 0) {
      buffer_.append(chunk, static_cast<size_t>(n));
    } else if (n == 0) {
      eof_ = true;
    } else if (errno == EINTR) {
      interrupted_ = true;
      return std::nullopt;
    } else if (errno == EIO && serial_) {  // the device went away (unplugged): the input ends
      eof_ = true;
    } else {
      throw InputError(path_ + ": read failed: " + std::strerror(errno));
    }
  }
}

}  // namespace ironcal::app
