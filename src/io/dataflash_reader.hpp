// Message level of the ArduPilot DataFlash (.bin) format (ArduPilot libraries/AP_Logger/LogStructure.h,
// pymavlink DFReader.py): every message is 0xA3 0x95, a type byte, then a body whose layout the FMT
// message (type 128) of that type gives. Messages are views into the file, not copies. A type whose
// FMT is inconsistent is skipped (File::skipped, one note each), bytes that are no message are
// stepped over to the next header, as pymavlink's DFReader does; only what leaves nothing to read
// (a broken FMT of FMT) throws InputError "NAME:OFFSET: what is wrong".
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace ironcal::app::dataflash {

constexpr unsigned char kHead1 = 0xA3, kHead2 = 0x95;  // LogStructure.h HEAD_BYTE1/2
constexpr uint8_t kFmtType = 128;                      // LOG_FORMAT_MSG
constexpr size_t kHeaderBytes = 3;                     // LOG_PACKET_HEADER_LEN
constexpr size_t kFmtBytes = 89;                       // header + type, length, name[4], format[16], labels[64]
// GPS time (weeks and ms of the week since the GPS epoch, 1980-01-06) runs ahead of UTC by the leap
// seconds since then, 18 from 2017 on (which a field model does not notice).
constexpr double kGpsEpochUnixS = 315964800, kGpsLeapS = 18, kGpsWeekS = 604800;

struct Column {
  std::string name;
  char type = 0;      ///< the format character
  size_t offset = 0;  ///< in the body (after the 3-byte header)
};

struct Format {
  uint8_t type = 0;
  size_t length = 0;  ///< whole message, header included
  std::string name, format;
  std::vector<Column> columns;
  size_t offset = 0;  ///< of its FMT message
};

/// A type whose FMT cannot be trusted: its messages are framed by the FMT's length and skipped.
struct Skipped {
  std::string name, why;
  size_t length = 0;  ///< whole message, as its FMT gives it (the firmware writes that many bytes)
  size_t offset = 0;  ///< of its FMT message
  size_t count = 0;   ///< messages skipped
};

struct Message {
  std::string_view body;  ///< after the 3-byte header, length - 3 bytes
  size_t offset = 0;      ///< of the message in the file
};

struct File {
  std::map<uint8_t, Format> formats;
  std::map<uint8_t, std::vector<Message>> messages;  ///< by type, in file order
  std::map<std::string, double> parameters;          ///< PARM: the first value of each name
  std::map<std::string, double> parameter_changes;   ///< PARM names set again to another value: the last
  std::vector<std::string> texts;                    ///< MSG texts (firmware version, frame)
  std::map<uint8_t, Skipped> skipped;                ///< types left out, by type
  std::vector<std::string> notes;                    ///< what was skipped, one line each
};

/// Bytes of a format character, 0 for one this reader does not know.
size_t char_size(char c);
/// Parses the whole file. `name` is used in messages.
File read(std::string_view bytes, const std::string& name);
/// The format named `name` (e.g. "IMU2"), or nullptr.
const Format* find(const File& f, const std::string& name);
/// The column named `name`, or nullptr.
const Column* column(const Format& fmt, const std::string& name);
/// The numeric value of a column, scaled as its format character says (c, C, e, E ×0.01, L ×1e-7).
double value(const Message& m, const Column& c);
/// A text column (n, N, Z) without its trailing NULs.
std::string text(const Message& m, const Column& c);

}  // namespace ironcal::app::dataflash
