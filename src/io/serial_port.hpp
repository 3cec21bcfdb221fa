// The input of `ironcal live`: standard input, a file or FIFO, or a serial device (termios, raw,
// 8N1 at --baud), read a line at a time as the bytes arrive.
#pragma once

#include <optional>
#include <string>

namespace ironcal::app {

/// The baud rates `--baud` takes (9600 … 921600).
bool is_supported_baud(int baud);

/// An open input; closes it when destroyed (standard input is left open).
class LiveInput {
 public:
  /// "-" is standard input; a terminal device is put in raw mode at `baud`, anything else
  /// (regular file, FIFO, pipe) is read as it is. Throws InputError naming the path or --baud.
  LiveInput(const std::string& path, int baud);
  ~LiveInput();
  LiveInput(const LiveInput&) = delete;
  LiveInput& operator=(const LiveInput&) = delete;

  bool is_serial() const { return serial_; }
  /// The next line without its end of line; nullopt at the end of the input, or when a signal
  /// interrupted the wait (`interrupted()` then says so). A last line without LF is returned.
  std::optional<std::string> next_line();
  bool interrupted() const { return interrupted_; }

 private:
  int fd_ = -1;
  bool owned_ = false, serial_ = false, interrupted_ = false, eof_ = false;
  std::string path_, buffer_;
  size_t start_ = 0;  ///< where the unread part of buffer_ begins
};

}  // namespace ironcal::app
