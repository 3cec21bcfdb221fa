// ULog message parser. Every read is bounds-checked against the message's own size, which is
// checked against the file, so no input reads out of bounds. Per the spec's parser
// requirements, a message cut off by the end of the file (or by the start of appended data) is
// discarded with a warning; everything else inconsistent is an InputError naming its offset.
#include "io/ulog_reader.hpp"

#include "util/errors.hpp"

#include <algorithm>
#include <cstring>

namespace ironcal::app::ulog {

namespace {

constexpr char kMagic[7] = {'U', 'L', 'o', 'g', '\x01', '\x12', '\x35'};
constexpr unsigned char kSyncMagic[8] = {0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12};
constexpr size_t kHeaderBytes = 16;
constexpr size_t kFlagBitsBytes = 40;  // compat[8], incompat[8], appended_offsets[3]

uint64_t le(std::string_view b, size_t at, size_t n) {
  uint64_t v = 0;
  for (size_t i = 0; i < n; ++i) v |= uint64_t(static_cast<unsigned char>(b[at + i])) << (8 * i);
  return v;
}

// One line whatever the bytes: control bytes become '?', long text is cut.
std::string printable(std::string_view s, size_t max = 60) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < max; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    out += (c < 0x20 || c >= 0x7F) ? '?' : s[i];
  }
  if (s.size() > max) out += "...";
  return out;
}

std::string type_name(char type) {
  const auto c = static_cast<unsigned char>(type);
  if (c >= 0x20 && c < 0x7F) return std::string("'") + type + "'";
  return "type " + std::to_string(c);
}

class Parser {
 public:
  Parser(std::string_view bytes, const std::string& name) : b_(bytes), name_(name) {}
  File run();

 private:
  [[noreturn]] void fail(size_t off, const std::string& msg) const {
    throw InputError(name_ + ":" + std::to_string(off) + ": " + msg);
  }
  void need(size_t off, char type, std::string_view body, size_t n) const {
    if (body.size() < n)
      fail(off, type_name(type) + " message of " + std::to_string(body.size()) + " bytes; it needs at least " +
                    std::to_string(n));
  }
  void dispatch(size_t off, char type, std::string_view body);
  void flag_bits(size_t off, std::string_view body);
  void format(size_t off, std::string_view body);
  Field field(size_t off, std::string_view text) const;
  // key "type name" + value of an 'I', 'M', 'P' or 'Q' message; returns the name.
  std::string key_value(size_t off, char type, std::string_view body, size_t skip, double* number);
  void subscribe(size_t off, std::string_view body);
  void data(size_t off, std::string_view body);
  size_t size_of(const std::string& format, size_t off, int depth);

  std::string_view b_;
  std::string name_;
  File f_;
  std::map<uint16_t, size_t> active_;  // msg_id -> index in f_.subscriptions
  std::map<std::string, size_t> sizes_;
  bool in_data_ = false;
  double last_t_ = 0;
};

File Parser::run() {
  if (b_.size() < sizeof kMagic || std::memcmp(b_.data(), kMagic, sizeof kMagic) != 0)
    fail(0, "not a ULog file (no ULog magic)");
  if (b_.size() < kHeaderBytes)
    fail(b_.size(), "the file ends inside the 16-byte ULog header");
  f_.version = static_cast<unsigned char>(b_[7]);
  f_.start_us = le(b_, 8, 8);
  size_t pos = kHeaderBytes, next_append = 0;
  while (pos < b_.size()) {
    const auto& app = f_.appended_offsets;
    while (next_append < app.size() && app[next_append] <= pos) ++next_append;
    const size_t limit = next_append < app.size() ? app[next_append] : b_.size();
    if (limit - pos < 3 || pos + 3 + le(b_, pos, 2) > limit) {
      const bool cut_by_append = limit < b_.size();
      f_.warnings.push_back(name_ + ":" + std::to_string(pos) + ": a message cut off by " +
                            (cut_by_append ? "the appended data at " + std::to_string(limit) : "the end of the file") +
                            " (" + std::to_string(limit - pos) + " bytes left); discarded");
      if (!cut_by_append) break;
      pos = limit;
      continue;
    }
    const size_t size = le(b_, pos, 2);
    dispatch(pos, b_[pos + 2], b_.substr(pos + 3, size));
    pos += 3 + size;
  }
  return std::move(f_);
}

void Parser::dispatch(size_t off, char type, std::string_view body) {
  if (type == 'B') return flag_bits(off, body);
  if (type == 'F') return format(off, body);
  if (type == 'A' || type == 'L' || type == 'C') in_data_ = true;  // the definitions end here
  double number = 0;
  switch (type) {
    case 'I': {
      const std::string key = key_value(off, type, body, 0, nullptr);
      const size_t key_len = static_cast<unsigned char>(body[0]);
      f_.info[key] = printable(body.substr(1 + key_len));
      return;
    }
    case 'M': key_value(off, type, body, 1, nullptr); return;
    case 'P': {
      const std::string key = key_value(off, type, body, 0, &number);
      if (in_data_) ++f_.parameter_changes;
      else f_.parameters[key] = number;
      return;
    }
    case 'Q': {
      const std::string key = key_value(off, type, body, 1, &number);
      f_.default_parameters[key] = number;
      return;
    }
    case 'A': return subscribe(off, body);
    case 'R': need(off, type, body, 2); active_.erase(static_cast<uint16_t>(le(body, 0, 2))); return;
    case 'D': return data(off, body);
    case 'L': need(off, type, body, 9); ++f_.logged_strings; return;
    case 'C': need(off, type, body, 11); ++f_.logged_strings; return;
    case 'S':
      need(off, type, body, 8);
      if (std::memcmp(body.data(), kSyncMagic, 8) != 0) fail(off, "'S' sync message without the sync magic");
      ++f_.sync_messages;
      return;
    case 'O':
      need(off, type, body, 2);
      f_.dropouts.push_back({last_t_, double(le(body, 0, 2)) * 1e-3, off});
      return;
    default: ++f_.unknown_messages; return;  // the spec: skip unknown messages by their size
  }
}

void Parser::flag_bits(size_t off, std::string_view body) {
  if (off != kHeaderBytes) fail(off, "'B' flag-bits message after the first message (it must follow the header)");
  need(off, 'B', body, kFlagBitsBytes);
  const auto incompat = [&](int i) { return static_cast<unsigned char>(body[8 + i]); };
  for (int i = 0; i < 8; ++i) {
    const unsigned unknown = i == 0 ? incompat(0) & ~1u : incompat(0 + i);
    if (unknown)
      fail(off, "unknown incompatible flag bits (incompat_flags[" + std::to_string(i) + "] = " +
                    std::to_string(incompat(i)) + "): the log uses a ULog feature this reader does not know");
  }
  if (!(incompat(0) & 1u)) return;
  for (int i = 0; i < 3; ++i) {
    const uint64_t a = le(body, 16 + 8 * i, 8);
    if (a == 0) continue;
    if (a < off + 3 + body.size() || a > b_.size() || (!f_.appended_offsets.empty() && a <= f_.appended_offsets.back()))
      fail(off, "appended-data offset " + std::to_string(a) + " is outside the file's data (" +
                    std::to_string(b_.size()) + " bytes) or out of order");
    f_.appended_offsets.push_back(static_cast<size_t>(a));
  }
  std::string list;
  for (size_t a : f_.appended_offsets) list += (list.empty() ? "" : ", ") + std::to_string(a);
  f_.warnings.push_back(name_ + ": data appended at offset(s) " + (list.empty() ? "none given" : list) +
                        " (flag bits); read as part of the data section");
}

Field Parser::field(size_t off, std::string_view text) const {
  const size_t sp = text.find(' ');
  if (sp == std::string_view::npos || sp == 0 || sp + 1 >= text.size())
    fail(off, "format field \"" + printable(text) + "\" is not \"type name\"");
  Field fl;
  std::string_view type = text.substr(0, sp);
  fl.name = std::string(text.substr(sp + 1));
  if (const size_t br = type.find('['); br != std::string_view::npos) {
    if (type.back() != ']' || br + 2 >= type.size())
      fail(off, "format field \"" + printable(text) + "\": bad array length");
    size_t n = 0;
    for (char c : type.substr(br + 1, type.size() - br - 2)) {
      if (c < '0' || c > '9' || n > 65535) fail(off, "format field \"" + printable(text) + "\": bad array length");
      n = n * 10 + size_t(c - '0');
    }
    if (n == 0 || n > 65535) fail(off, "format field \"" + printable(text) + "\": bad array length");
    fl.count = n;
    fl.is_array = true;
    type = type.substr(0, br);
  }
  fl.type = std::string(type);
  fl.basic = basic_of(type);
  return fl;
}

void Parser::format(size_t off, std::string_view body) {
  const size_t colon = body.find(':');
  if (colon == std::string_view::npos || colon == 0) fail(off, "'F' format message without \"name:\"");
  Format fm;
  fm.name = std::string(body.substr(0, colon));
  fm.offset = off;
  std::string_view rest = body.substr(colon + 1);
  while (!rest.empty()) {
    const size_t semi = rest.find(';');
    const std::string_view item = rest.substr(0, semi);
    if (!item.empty() && item.find_first_not_of('\0') != std::string_view::npos) fm.fields.push_back(field(off, item));
    rest = semi == std::string_view::npos ? std::string_view() : rest.substr(semi + 1);
  }
  if (fm.fields.empty()) fail(off, "format \"" + printable(fm.name) + "\" has no fields");
  f_.formats[fm.name] = std::move(fm);
}

std::string Parser::key_value(size_t off, char type, std::string_view body, size_t skip, double* number) {
  need(off, type, body, skip + 1);
  const size_t key_len = static_cast<unsigned char>(body[skip]);
  if (skip + 1 + key_len > body.size())
    fail(off, type_name(type) + " message: key of " + std::to_string(key_len) + " bytes in a message of " +
                  std::to_string(body.size()));
  const std::string_view key = body.substr(skip + 1, key_len), value = body.substr(skip + 1 + key_len);
  const size_t sp = key.find(' ');
  if (sp == std::string_view::npos) fail(off, type_name(type) + " message: key \"" + printable(key) + "\" is not \"type name\"");
  if (number) {  // parameters are int32_t or float
    const std::string_view t = key.substr(0, sp);
    if ((t != "int32_t" && t != "float") || value.size() != 4)
      fail(off, "parameter \"" + printable(key) + "\" with a " + std::to_string(value.size()) +
                    "-byte value (int32_t or float expected)");
    const FieldRef ref{t == "float" ? Basic::Float : Basic::Int32, 0, 1};
    *number = value_at(value, ref, 0);
  }
  return std::string(key.substr(sp + 1));
}

size_t Parser::size_of(const std::string& name, size_t off, int depth) {
  if (const auto it = sizes_.find(name); it != sizes_.end()) return it->second;
  if (depth > 32) fail(off, "format \"" + printable(name) + "\" nests itself");
  const auto it = f_.formats.find(name);
  if (it == f_.formats.end()) fail(off, "type \"" + printable(name) + "\" is neither basic nor defined by an 'F' message");
  size_t total = 0;
  for (const Field& fl : it->second.fields) {
    const size_t one = fl.basic != Basic::Nested ? basic_size(fl.basic) : size_of(fl.type, off, depth + 1);
    total += one * fl.count;
    if (total > 65535) fail(off, "format \"" + printable(name) + "\" is larger than any message can hold");
  }
  return sizes_[name] = total;
}

void Parser::subscribe(size_t off, std::string_view body) {
  need(off, 'A', body, 4);
  Subscription s;
  s.multi_id = static_cast<unsigned char>(body[0]);
  s.msg_id = static_cast<uint16_t>(le(body, 1, 2));
  s.name = std::string(body.substr(3));
  s.offset = off;
  const auto it = f_.formats.find(s.name);
  if (it == f_.formats.end()) fail(off, "subscription to \"" + printable(s.name) + "\", which no 'F' message defines");
  if (active_.count(s.msg_id)) fail(off, "msg_id " + std::to_string(s.msg_id) + " subscribed twice");
  s.size = size_of(s.name, off, 0);
  size_t at = 0, padding_tail = 0;
  for (const Field& fl : it->second.fields) {
    const size_t one = fl.basic != Basic::Nested ? basic_size(fl.basic) : size_of(fl.type, off, 1);
    const bool pad = fl.name.rfind("_padding", 0) == 0;
    padding_tail = pad ? padding_tail + one * fl.count : 0;  // trailing padding may be left out
    if (!pad) s.fields[fl.name] = FieldRef{fl.basic, at, fl.count};
    at += one * fl.count;
  }
  s.min_size = s.size - padding_tail;
  active_[s.msg_id] = f_.subscriptions.size();
  f_.subscriptions.push_back(std::move(s));
}

void Parser::data(size_t off, std::string_view body) {
  need(off, 'D', body, 2);
  const auto id = static_cast<uint16_t>(le(body, 0, 2));
  const auto it = active_.find(id);
  if (it == active_.end()) fail(off, "'D' message for msg_id " + std::to_string(id) + ", which no 'A' message subscribed");
  Subscription& s = f_.subscriptions[it->second];
  const std::string_view payload = body.substr(2);
  if (payload.size() < s.min_size || payload.size() > s.size)
    fail(off, "'D' message of " + s.name + " with " + std::to_string(payload.size()) + " bytes; its format needs " +
                  (s.min_size == s.size ? std::to_string(s.size) : std::to_string(s.min_size) + "-" + std::to_string(s.size)));
  s.data.push_back({payload, off});
  const auto ts = s.fields.find("timestamp");
  if (ts != s.fields.end() && ts->second.basic == Basic::UInt64 && ts->second.count == 1)
    last_t_ = std::max(last_t_, value_at(payload, ts->second, 0) * 1e-6);
}

}  // namespace

size_t basic_size(Basic t) {
  switch (t) {
    case Basic::Int16: case Basic::UInt16: return 2;
    case Basic::Int32: case Basic::UInt32: case Basic::Float: return 4;
    case Basic::Int64: case Basic::UInt64: case Basic::Double: return 8;
    case Basic::Nested: return 0;
    default: return 1;
  }
}

Basic basic_of(std::string_view t) {
  static const std::pair<const char*, Basic> kTypes[] = {
      {"int8_t", Basic::Int8},   {"uint8_t", Basic::UInt8},   {"int16_t", Basic::Int16},
      {"uint16_t", Basic::UInt16}, {"int32_t", Basic::Int32}, {"uint32_t", Basic::UInt32},
      {"int64_t", Basic::Int64}, {"uint64_t", Basic::UInt64}, {"float", Basic::Float},
      {"double", Basic::Double}, {"bool", Basic::Bool},       {"char", Basic::Char}};
  for (const auto& [n, b] : kTypes)
    if (t == n) return b;
  return Basic::Nested;
}

File read(std::string_view bytes, const std::string& name) { return Parser(bytes, name).run(); }

double value_at(std::string_view p, const FieldRef& f, size_t index) {
  const size_t n = basic_size(f.basic), at = f.offset + index * n;
  const uint64_t u = le(p, at, n);
  switch (f.basic) {
    case Basic::Int8: return double(int8_t(u));
    case Basic::Int16: return double(int16_t(u));
    case Basic::Int32: return double(int32_t(u));
    case Basic::Int64: return double(int64_t(u));
    case Basic::Float: { uint32_t w = uint32_t(u); float x; std::memcpy(&x, &w, 4); return x; }
    case Basic::Double: { double x; std::memcpy(&x, &u, 8); return x; }
    default: return double(u);
  }
}

}  // namespace ironcal::app::ulog
