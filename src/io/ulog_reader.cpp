// ULog message parser. Every read is bounds-checked against the message's own size, which is
// checked against the file, so no input reads out of bounds. Per the spec's parser requirements
// (docs/en/dev_log/ulog_file_format.md, "Parser requirements": skip unknown or corrupt messages,
// read a log cut off mid-message) what cannot be parsed is skipped and counted, one note per kind
// and topic naming its first offset; only an unknown incompatible flag bit refuses the log.
#include "io/ulog_reader.hpp"

#include "util/errors.hpp"
#include "util/memory.hpp"

#include <algorithm>
#include <cmath>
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

// What one message could not be: skipped by dispatch with a note.
struct Unparsed {
  std::string key, why;  // key groups the notes (kind and topic)
};
// Why a subscribed format has no size.
struct BadFormat {
  std::string why;
};

class Parser {
 public:
  Parser(std::string_view bytes, const std::string& name) : b_(bytes), name_(name) {}
  File run(bool mapped_file);

 private:
  [[noreturn]] void fail(size_t off, const std::string& msg) const {
    throw InputError(name_ + ":" + std::to_string(off) + ": " + msg);
  }
  [[noreturn]] static void bad(const std::string& key, const std::string& why) { throw Unparsed{key, why}; }
  static void need(char type, std::string_view body, size_t n) {
    if (body.size() < n)
      bad(std::string(1, type) + " short", type_name(type) + " message of " + std::to_string(body.size()) +
                                               " bytes; it needs at least " + std::to_string(n));
  }
  void skip(size_t off, const Unparsed& u);
  void skip_notes();
  void dispatch(size_t off, char type, std::string_view body);
  void flag_bits(size_t off, std::string_view body);
  void format(size_t off, std::string_view body);
  Field field(const std::string& format, std::string_view text);
  // key "type name" + value of an 'I', 'M', 'P' or 'Q' message; returns the name.
  std::string key_value(char type, std::string_view body, size_t skip, double* number);
  void subscribe(size_t off, std::string_view body);
  void data(size_t off, std::string_view body);
  // 'D' messages per msg_id, from a walk over the message headers before the parse, so that each
  // subscription's vector is sized once: the whole file where its data messages fit in
  // kCountedDataBytes, else those first bytes of them, scaled to the file's size with a margin (a
  // log's topics run at steady rates; a second walk over a large file costs as much again as the
  // parse's). Where the count falls short or the walk loses its way, the vectors just grow.
  void count_data(bool mapped_file);
  static constexpr size_t kCountedDataBytes = size_t(8) << 20;
  static constexpr double kCountMargin = 1.05;
  // Each message's size gives the next one's offset: a chain of loads the hardware cannot run
  // ahead of, so the bytes some messages further on are asked for in advance (a hint only).
  void prefetch_ahead(size_t pos) const {
    constexpr size_t kAhead = 4096;
    if (pos + kAhead < b_.size()) __builtin_prefetch(b_.data() + pos + kAhead);
  }
  size_t size_of(const std::string& format, int depth);

  std::string_view b_;
  std::string name_;
  File f_;
  struct Skip {
    size_t first = 0, count = 0;
    std::string why;
  };
  std::map<std::string, Skip> skips_;  // by Unparsed::key, in key order
  std::map<uint16_t, std::string> ignored_;  // msg_id -> topic of a skipped subscription
  static constexpr size_t kInactive = SIZE_MAX;
  std::vector<size_t> active_ = std::vector<size_t>(65536, kInactive);  // msg_id -> index in f_.subscriptions
  std::vector<FieldRef> timestamp_;    // by index in f_.subscriptions: its uint64 timestamp (Nested: none)
  std::vector<uint32_t> data_count_ = std::vector<uint32_t>(65536, 0);  // count_data's, by msg_id
  std::map<std::string, size_t> sizes_;
  bool in_data_ = false;
  double last_t_ = 0;
};

File Parser::run(bool mapped_file) {
  if (b_.size() < sizeof kMagic || std::memcmp(b_.data(), kMagic, sizeof kMagic) != 0)
    fail(0, "not a ULog file (no ULog magic)");
  if (b_.size() < kHeaderBytes)
    fail(b_.size(), "the file ends inside the 16-byte ULog header");
  f_.version = static_cast<unsigned char>(b_[7]);
  f_.start_us = le(b_, 8, 8);
  f_.begin = b_.data();
  count_data(mapped_file);
  size_t pos = kHeaderBytes, next_append = 0;
  MappedReadWindow window(b_.data(), b_.data() + b_.size(), mapped_file);
  while (pos < b_.size()) {
    window(b_.data() + pos);
    prefetch_ahead(pos);
    const auto& app = f_.appended_offsets;
    while (next_append < app.size() && app[next_append] <= pos) ++next_append;
    const size_t limit = next_append < app.size() ? app[next_append] : b_.size();
    if (limit - pos < 3 || pos + 3 + le(b_, pos, 2) > limit) {
      const bool cut_by_append = limit < b_.size();
      f_.notes.push_back(name_ + ":" + std::to_string(pos) + ": a message cut off by " +
                            (cut_by_append ? "the appended data at " + std::to_string(limit) : "the end of the file") +
                            " (" + std::to_string(limit - pos) + " bytes left); discarded");
      if (!cut_by_append) break;
      pos = limit;
      continue;
    }
    const size_t size = le(b_, pos, 2);
    try {
      dispatch(pos, b_[pos + 2], b_.substr(pos + 3, size));
    } catch (const Unparsed& u) {
      skip(pos, u);
    }
    pos += 3 + size;
  }
  skip_notes();
  return std::move(f_);
}

void Parser::count_data(bool mapped_file) {
  size_t pos = kHeaderBytes, first_data = 0;
  bool seen_data = false, whole = true;
  MappedReadWindow window(b_.data(), b_.data() + b_.size(), mapped_file);
  while (pos + 3 <= b_.size()) {
    if (seen_data && pos - first_data >= kCountedDataBytes) {
      whole = false;
      break;
    }
    window(b_.data() + pos);
    prefetch_ahead(pos);
    const size_t size = le(b_, pos, 2);
    if (pos + 3 + size > b_.size()) break;
    if (b_[pos + 2] == 'D' && size >= 2) {
      if (!seen_data) first_data = pos, seen_data = true;
      ++data_count_[le(b_, pos + 3, 2)];
    }
    pos += 3 + size;
  }
  if (whole) return;
  const double scale = static_cast<double>(b_.size() - first_data) / static_cast<double>(pos - first_data);
  for (uint32_t& n : data_count_)
    if (n) n = static_cast<uint32_t>(std::min(4e9, std::ceil(n * scale * kCountMargin) + 16));
}

void Parser::skip(size_t off, const Unparsed& u) {
  Skip& s = skips_[u.key];
  if (!s.count++) s.first = off, s.why = u.why;
}

void Parser::skip_notes() {
  constexpr size_t kMaxNotes = 20;  // a garbled file can make thousands of kinds
  size_t shown = 0, rest = 0;
  for (const auto& [key, s] : skips_) {
    if (shown++ >= kMaxNotes) { rest += s.count; continue; }
    f_.notes.push_back(name_ + ":" + std::to_string(s.first) + ": " + s.why + "; skipped" +
                       (s.count > 1 ? " (" + std::to_string(s.count) + " such messages)" : ""));
  }
  if (rest)
    f_.notes.push_back(name_ + ": " + std::to_string(rest) + " further messages of " + std::to_string(shown - kMaxNotes) +
                       " other kinds skipped");
}

void Parser::dispatch(size_t off, char type, std::string_view body) {
  if (type == 'B') return flag_bits(off, body);
  if (type == 'F') return format(off, body);
  if (type == 'A' || type == 'L' || type == 'C') in_data_ = true;  // the definitions end here
  double number = 0;
  switch (type) {
    case 'I': {
      const std::string key = key_value(type, body, 0, nullptr);
      const size_t key_len = static_cast<unsigned char>(body[0]);
      f_.info[key] = printable(body.substr(1 + key_len));
      return;
    }
    case 'M': key_value(type, body, 1, nullptr); return;
    case 'P': {
      const std::string key = key_value(type, body, 0, &number);
      if (in_data_) ++f_.parameter_changes;
      else f_.parameters[key] = number;
      return;
    }
    case 'Q': {
      const std::string key = key_value(type, body, 1, &number);
      f_.default_parameters[key] = number;
      return;
    }
    case 'A': return subscribe(off, body);
    case 'R': {
      need(type, body, 2);
      const auto id = static_cast<uint16_t>(le(body, 0, 2));
      active_[id] = kInactive;
      ignored_.erase(id);
      return;
    }
    case 'D': return data(off, body);
    case 'L': need(type, body, 9); ++f_.logged_strings; return;
    case 'C': need(type, body, 11); ++f_.logged_strings; return;
    case 'S':
      need(type, body, 8);
      if (std::memcmp(body.data(), kSyncMagic, 8) != 0) bad("S magic", "'S' sync message without the sync magic");
      ++f_.sync_messages;
      return;
    case 'O':
      need(type, body, 2);
      f_.dropouts.push_back({last_t_, double(le(body, 0, 2)) * 1e-3, off});
      return;
    default: ++f_.unknown_messages; return;  // the spec: skip unknown messages by their size
  }
}

void Parser::flag_bits(size_t off, std::string_view body) {
  if (off != kHeaderBytes) bad("B late", "'B' flag-bits message after the first message (it must follow the header)");
  need('B', body, kFlagBitsBytes);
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
    if (a < off + 3 + body.size() || a > b_.size() || (!f_.appended_offsets.empty() && a <= f_.appended_offsets.back())) {
      skip(off, {"B offset", "appended-data offset " + std::to_string(a) + " is outside the file's data (" +
                                 std::to_string(b_.size()) + " bytes) or out of order"});
      continue;
    }
    f_.appended_offsets.push_back(static_cast<size_t>(a));
  }
  std::string list;
  for (size_t a : f_.appended_offsets) list += (list.empty() ? "" : ", ") + std::to_string(a);
  f_.notes.push_back(name_ + ": data appended at offset(s) " + (list.empty() ? "none given" : list) +
                        " (flag bits); read as part of the data section");
}

// A field "type name" or "type[n] name"; Unparsed naming the format otherwise.
Field Parser::field(const std::string& format, std::string_view text) {
  const std::string key = "F " + format;
  const auto bad_field = [&](const char* what) {
    bad(key, "format \"" + printable(format) + "\": field \"" + printable(text) + "\" " + what);
  };
  const size_t sp = text.find(' ');
  if (sp == std::string_view::npos || sp == 0 || sp + 1 >= text.size()) bad_field("is not \"type name\"");
  Field fl;
  std::string_view type = text.substr(0, sp);
  fl.name = std::string(text.substr(sp + 1));
  if (const size_t br = type.find('['); br != std::string_view::npos) {
    if (type.back() != ']' || br + 2 >= type.size()) bad_field("has a bad array length");
    size_t n = 0;
    for (char c : type.substr(br + 1, type.size() - br - 2)) {
      if (c < '0' || c > '9' || n > 65535) bad_field("has a bad array length");
      n = n * 10 + size_t(c - '0');
    }
    if (n == 0 || n > 65535) bad_field("has a bad array length");
    fl.count = n;
    fl.is_array = true;
    type = type.substr(0, br);
  }
  fl.type = std::string(type);
  fl.basic = basic_of(type);
  return fl;
}

// An unreadable format is left out (f_.unreadable says why); what uses it is skipped in turn.
void Parser::format(size_t off, std::string_view body) {
  const size_t colon = body.find(':');
  if (colon == std::string_view::npos || colon == 0) bad("F name", "'F' format message without \"name:\"");
  Format fm;
  fm.name = std::string(body.substr(0, colon));
  fm.offset = off;
  try {
    std::string_view rest = body.substr(colon + 1);
    while (!rest.empty()) {
      const size_t semi = rest.find(';');
      const std::string_view item = rest.substr(0, semi);
      if (!item.empty() && item.find_first_not_of('\0') != std::string_view::npos) fm.fields.push_back(field(fm.name, item));
      rest = semi == std::string_view::npos ? std::string_view() : rest.substr(semi + 1);
    }
    if (fm.fields.empty()) bad("F " + fm.name, "format \"" + printable(fm.name) + "\" has no fields");
  } catch (const Unparsed& u) {
    f_.unreadable[fm.name] = u.why;
    f_.formats.erase(fm.name);
    sizes_.clear();
    throw;
  }
  sizes_.clear();  // a nested format may have changed
  f_.formats[fm.name] = std::move(fm);
}

std::string Parser::key_value(char type, std::string_view body, size_t skip, double* number) {
  need(type, body, skip + 1);
  const std::string key_kind = std::string(1, type) + " key";
  const size_t key_len = static_cast<unsigned char>(body[skip]);
  if (skip + 1 + key_len > body.size())
    bad(key_kind, type_name(type) + " message: key of " + std::to_string(key_len) + " bytes in a message of " +
                      std::to_string(body.size()));
  const std::string_view key = body.substr(skip + 1, key_len), value = body.substr(skip + 1 + key_len);
  const size_t sp = key.find(' ');
  if (sp == std::string_view::npos) bad(key_kind, type_name(type) + " message: key \"" + printable(key) + "\" is not \"type name\"");
  if (number) {  // parameters are int32_t or float
    const std::string_view t = key.substr(0, sp);
    if ((t != "int32_t" && t != "float") || value.size() != 4)
      bad(key_kind + " " + std::string(key), "parameter \"" + printable(key) + "\" with a " + std::to_string(value.size()) +
                                                 "-byte value (int32_t or float expected)");
    const FieldRef ref{t == "float" ? Basic::Float : Basic::Int32, 0, 1};
    *number = value_at(value, ref, 0);
  }
  return std::string(key.substr(sp + 1));
}

// Throws BadFormat; subscribe turns it into a skipped subscription.
size_t Parser::size_of(const std::string& name, int depth) {
  if (const auto it = sizes_.find(name); it != sizes_.end()) return it->second;
  if (depth > 32) throw BadFormat{"format \"" + printable(name) + "\" nests itself"};
  const auto it = f_.formats.find(name);
  if (it == f_.formats.end()) {
    const auto u = f_.unreadable.find(name);
    throw BadFormat{"type \"" + printable(name) + "\" is " +
                    (u != f_.unreadable.end() ? "unreadable (" + u->second + ")" : "neither basic nor defined by an 'F' message")};
  }
  size_t total = 0;
  for (const Field& fl : it->second.fields) {
    const size_t one = fl.basic != Basic::Nested ? basic_size(fl.basic) : size_of(fl.type, depth + 1);
    total += one * fl.count;
    if (total > 65535) throw BadFormat{"format \"" + printable(name) + "\" is larger than any message can hold"};
  }
  return sizes_[name] = total;
}

void Parser::subscribe(size_t off, std::string_view body) {
  need('A', body, 4);
  Subscription s;
  s.multi_id = static_cast<unsigned char>(body[0]);
  s.msg_id = static_cast<uint16_t>(le(body, 1, 2));
  s.name = std::string(body.substr(3));
  s.offset = off;
  if (active_[s.msg_id] != kInactive) {  // the spec reuses a msg_id only after 'R'; the later one wins
    skip(off, {"A twice", "msg_id " + std::to_string(s.msg_id) + " subscribed again without an 'R' (the later 'A' is used)"});
    active_[s.msg_id] = kInactive;
  }
  ignored_.erase(s.msg_id);
  try {
    s.size = size_of(s.name, 0);  // throws BadFormat where the format is missing or unreadable
    const auto it = f_.formats.find(s.name);
    if (it == f_.formats.end()) throw BadFormat{"no 'F' message defines it"};
    size_t at = 0, padding_tail = 0;
    for (const Field& fl : it->second.fields) {
      const size_t one = fl.basic != Basic::Nested ? basic_size(fl.basic) : size_of(fl.type, 1);
      const bool pad = fl.name.rfind("_padding", 0) == 0;
      padding_tail = pad ? padding_tail + one * fl.count : 0;  // trailing padding may be left out
      if (!pad) s.fields[fl.name] = FieldRef{fl.basic, at, fl.count};
      at += one * fl.count;
    }
    s.min_size = s.size - padding_tail;
  } catch (const BadFormat& e) {
    const std::string topic = printable(s.name);
    f_.unreadable.emplace(s.name, e.why);
    ignored_[s.msg_id] = topic;
    bad("A " + topic, "subscription to \"" + topic + "\" (msg_id " + std::to_string(s.msg_id) + "): " + e.why +
                          "; its 'D' messages are left out");
  }
  active_[s.msg_id] = f_.subscriptions.size();
  reserve_huge(s.data, data_count_[s.msg_id], true);
  const auto ts = s.fields.find("timestamp");  // looked up once, not per 'D' message
  timestamp_.push_back(ts != s.fields.end() && ts->second.basic == Basic::UInt64 && ts->second.count == 1 ? ts->second : FieldRef{});
  f_.subscriptions.push_back(std::move(s));
}

void Parser::data(size_t off, std::string_view body) {
  need('D', body, 2);
  const auto id = static_cast<uint16_t>(le(body, 0, 2));
  const size_t index = active_[id];
  if (index == kInactive) {
    if (const auto ig = ignored_.find(id); ig != ignored_.end())
      bad("D of " + ig->second, "'D' messages of the skipped subscription to " + ig->second);
    bad("D id " + std::to_string(id), "'D' message for msg_id " + std::to_string(id) + ", which no 'A' message subscribed");
  }
  Subscription& s = f_.subscriptions[index];
  const std::string_view payload = body.substr(2);
  if (payload.size() < s.min_size || payload.size() > s.size)
    bad("D size " + s.name + " " + std::to_string(s.multi_id),
        "'D' message of " + printable(s.name) + " instance " + std::to_string(s.multi_id) + " with " + std::to_string(payload.size()) +
            " bytes; its format needs " +
            (s.min_size == s.size ? std::to_string(s.size) : std::to_string(s.min_size) + "-" + std::to_string(s.size)));
  s.data.push_back(DataMessage(b_.data() + off));
  const FieldRef& ts = timestamp_[index];
  if (ts.basic == Basic::UInt64) last_t_ = std::max(last_t_, value_at(payload, ts, 0) * 1e-6);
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

File read(std::string_view bytes, const std::string& name, bool mapped_file) { return Parser(bytes, name).run(mapped_file); }

}  // namespace ironcal::app::ulog
