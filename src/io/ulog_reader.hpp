// Message level of the PX4 ULog format (PX4-Autopilot docs/en/dev_log/ulog_file_format.md):
// header, definitions and data sections split into formats, subscriptions and the payloads of
// their 'D' messages (views into the file, not copies). What cannot be parsed is skipped with a
// note, as the spec's parser requirements ask: an unreadable format (and what subscribes to it), a
// 'D' message of the wrong size or of a msg_id no 'A' subscribed, a malformed message. Only what
// leaves nothing to read throws InputError "NAME:OFFSET: what is wrong" (no magic, an unknown
// incompatible flag bit).
#pragma once

#include <cstdint>
#include <cstring>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace ironcal::app::ulog {

enum class Basic { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float, Double, Bool, Char, Nested };

struct Field {
  std::string type;  ///< as written: "float", "uint64_t", or another format's name
  Basic basic = Basic::Nested;
  size_t count = 1;  ///< array length (1 for a scalar)
  bool is_array = false;
  std::string name;
};

struct Format {
  std::string name;
  std::vector<Field> fields;
  size_t offset = 0;  ///< of its 'F' message, for messages
};

/// Where a top-level field of a subscribed message sits in its payload.
struct FieldRef {
  Basic basic = Basic::Nested;
  size_t offset = 0, count = 1;
};


namespace detail {
/// The little-endian unsigned integer of N bytes at p (one load where the compiler sees the pattern).
template <int N> uint64_t le_bytes(const char* p) {
  uint64_t v = 0;
  for (int i = 0; i < N; ++i) v |= uint64_t(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}
}  // namespace detail

/// A 'D' message: where it starts in the file (its 3-byte header). One pointer: logs hold millions
/// of them, and every byte of their views is memory faulted in (docs/performance.md).
class DataMessage {
 public:
  DataMessage() = default;
  explicit DataMessage(const char* message) : at_(message) {}
  /// After msg_id; may lack the trailing _padding.
  std::string_view payload() const { return {at_ + 5, static_cast<size_t>(detail::le_bytes<2>(at_)) - 2}; }
  const char* start() const { return at_; }

 private:
  const char* at_ = nullptr;
};

struct Subscription {
  std::string name;
  int multi_id = 0;
  uint16_t msg_id = 0;
  size_t size = 0, min_size = 0;  ///< with and without the trailing _padding fields
  std::map<std::string, FieldRef> fields;  ///< top-level fields except _padding
  std::vector<DataMessage> data;
  size_t offset = 0;  ///< of its 'A' message
};

struct Dropout {
  double t = 0;  ///< s, the last data timestamp before it
  double duration = 0;  ///< s
  size_t offset = 0;
};

struct File {
  int version = 0;
  uint64_t start_us = 0;
  std::map<std::string, Format> formats;
  std::vector<Subscription> subscriptions;  ///< in the order of their 'A' messages
  std::map<std::string, double> parameters;  ///< initial values ('P' in the definitions)
  std::map<std::string, double> default_parameters;  ///< 'Q'
  std::map<std::string, std::string> info;  ///< 'I' values, strings or numbers as text
  std::vector<Dropout> dropouts;
  std::vector<size_t> appended_offsets;  ///< non-zero offsets of the flag-bits message
  size_t logged_strings = 0, sync_messages = 0, unknown_messages = 0, parameter_changes = 0;
  std::map<std::string, std::string> unreadable;  ///< topic → why its format or subscription was skipped
  std::vector<std::string> notes;  ///< what was skipped, one line per kind and topic
  const char* begin = nullptr;     ///< the file's first byte, for offsets
  /// The offset of a 'D' message in the file.
  size_t offset_of(const DataMessage& d) const { return static_cast<size_t>(d.start() - begin); }
};

/// Bytes of a basic type (0 for Nested).
size_t basic_size(Basic t);
/// The basic type named `t` ("float", "uint64_t", ...), or Nested for any other name.
Basic basic_of(std::string_view t);

/// Parses the whole file. `name` is used in messages. `mapped_file`: the bytes are a read-only
/// file mapping, whose pages the walk faults in ahead and releases behind it.
File read(std::string_view bytes, const std::string& name, bool mapped_file = false);

/// Little-endian value of a basic type at payload[offset + index*size]; caller checked bounds.
/// Inline: the readers call it for every field of millions of messages.
inline double value_at(std::string_view payload, const FieldRef& f, size_t index) {
  using detail::le_bytes;
  const char* at = payload.data() + f.offset;
  switch (f.basic) {
    case Basic::Int8: return double(int8_t(le_bytes<1>(at + index)));
    case Basic::UInt8: case Basic::Bool: case Basic::Char: return double(le_bytes<1>(at + index));
    case Basic::Int16: return double(int16_t(le_bytes<2>(at + 2 * index)));
    case Basic::UInt16: return double(le_bytes<2>(at + 2 * index));
    case Basic::Int32: return double(int32_t(le_bytes<4>(at + 4 * index)));
    case Basic::UInt32: return double(le_bytes<4>(at + 4 * index));
    case Basic::Int64: return double(int64_t(le_bytes<8>(at + 8 * index)));
    case Basic::UInt64: return double(le_bytes<8>(at + 8 * index));
    case Basic::Float: {
      const uint32_t w = uint32_t(le_bytes<4>(at + 4 * index));
      float x;
      std::memcpy(&x, &w, 4);
      return x;
    }
    case Basic::Double: {
      const uint64_t w = le_bytes<8>(at + 8 * index);
      double x;
      std::memcpy(&x, &w, 8);
      return x;
    }
    case Basic::Nested: break;
  }
  return 0;
}

}  // namespace ironcal::app::ulog
