// DataFlash message parser. Each message's length comes from its FMT, which is checked against the
// sizes of its format characters, and against the file before the body is read, so no input reads
// out of bounds. What cannot be read is stepped over with a note naming its offset: a type whose
// FMT is inconsistent (its messages framed by the FMT's length), bytes that are no message (up to
// the next header of a known type), a message cut off by the end of the file.
#include "io/dataflash_reader.hpp"

#include "util/errors.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>

namespace ironcal::app::dataflash {

namespace {

uint64_t le(std::string_view b, size_t at, size_t n) {
  uint64_t v = 0;
  for (size_t i = 0; i < n; ++i) v |= uint64_t(static_cast<unsigned char>(b[at + i])) << (8 * i);
  return v;
}

template <class T> T le_as(std::string_view b, size_t at) {
  const uint64_t u = le(b, at, sizeof(T));
  T v;
  std::memcpy(&v, &u, sizeof v);  // little-endian host, as in the ULog reader
  return v;
}

double half_to_double(uint16_t h) {
  const int e = (h >> 10) & 0x1F, m = h & 0x3FF;
  const double s = (h & 0x8000) ? -1.0 : 1.0;
  if (e == 0) return s * std::ldexp(m, -24);
  if (e == 31) return m ? NAN : s * INFINITY;
  return s * std::ldexp(1024 + m, e - 25);
}

// Up to the first NUL; control bytes become '?'.
std::string cstr(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (c == '\0') break;
    out += (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7F) ? '?' : c;
  }
  return out;
}

std::string hex(unsigned char c) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%02X", c);
  return b;
}

class Parser {
 public:
  Parser(std::string_view bytes, const std::string& name) : b_(bytes), name_(name) {
    Format fmt{kFmtType, kFmtBytes, "FMT", "BBnNZ", {}, 0};
    fmt.columns = layout("FMT", "BBnNZ", "Type,Length,Name,Format,Columns", nullptr);
    f_.formats[kFmtType] = fmt;
  }
  File run();

 private:
  [[noreturn]] void fail(size_t off, const std::string& msg) const {
    throw InputError(name_ + ":" + std::to_string(off) + ": " + msg);
  }
  std::string where(size_t off) const { return name_ + ":" + std::to_string(off) + ": "; }
  std::vector<Column> layout(const std::string& name, const std::string& format, const std::string& labels,
                             std::string* why) const;
  void format(const Message& m);
  void skip_type(const Format& fmt, const std::string& why);
  void parameter(const Format& fmt, const Message& m);
  // The length of the message at pos, 0 when there is none there (no header, a type no FMT framed).
  size_t framed(size_t pos, std::string* why) const;
  size_t resync(size_t pos) const;
  void notes(size_t garbage_runs, size_t garbage_bytes, size_t first_at, const std::string& first_why);

  std::string_view b_;
  std::string name_;
  File f_;
};

// Column names from the FMT's comma list. ArduPilot's FMT of FMT named four columns for its five
// format characters until Copter 3.1 (libraries/DataFlash/DataFlash.h, LOG_COMMON_STRUCTURES:
// "FMT", "BBnNZ", "Type,Length,Name,Format"); pymavlink's DFReader names the fifth "Columns" too.
// Otherwise a mismatch, or an unknown format character, leaves the type unreadable (`why`).
std::vector<Column> Parser::layout(const std::string& name, const std::string& format, const std::string& labels,
                                   std::string* why) const {
  std::vector<std::string> names(1);
  for (char c : labels) {
    if (c == ',') names.emplace_back();
    else names.back().push_back(c);
  }
  if (labels.empty()) names.clear();
  if (name == "FMT" && format == "BBnNZ" && labels == "Type,Length,Name,Format") names.emplace_back("Columns");
  const auto bad = [&](const std::string& w) {
    if (why) *why = w;
    return std::vector<Column>{};
  };
  if (names.size() != format.size())
    return bad(std::to_string(format.size()) + " format characters but " + std::to_string(names.size()) + " column names");
  std::vector<Column> cols;
  size_t at = 0;
  for (size_t i = 0; i < format.size(); ++i) {
    const size_t n = char_size(format[i]);
    if (!n) return bad("unknown format character '" + cstr(format.substr(i, 1)) + "' (column " + cstr(names[i]) + ")");
    cols.push_back({names[i], format[i], at});
    at += n;
  }
  return cols;
}

void Parser::skip_type(const Format& fmt, const std::string& why) {
  Skipped& s = f_.skipped[fmt.type];
  const size_t before = s.count;
  s = Skipped{fmt.name, why, fmt.length, fmt.offset, before};
  if (const auto it = f_.messages.find(fmt.type); it != f_.messages.end()) {  // read under another layout
    s.count += it->second.size();
    f_.messages.erase(it);
  }
  f_.formats.erase(fmt.type);
}

void Parser::format(const Message& m) {
  const Format& ff = f_.formats.at(kFmtType);
  const auto type = static_cast<uint8_t>(value(m, ff.columns[0]));
  const auto length = static_cast<size_t>(value(m, ff.columns[1]));
  Format fmt{type, length, text(m, ff.columns[2]), text(m, ff.columns[3]), {}, m.offset};
  std::string why;
  fmt.columns = layout(fmt.name, fmt.format, text(m, ff.columns[4]), &why);
  size_t body = 0;
  for (char c : fmt.format) body += char_size(c);
  if (why.empty() && length != kHeaderBytes + body)
    why = "its FMT gives length " + std::to_string(length) + " but its format \"" + cstr(fmt.format) + "\" needs " +
          std::to_string(kHeaderBytes + body);
  const auto it = f_.formats.find(type);
  if (type == kFmtType) {  // the FMT of FMT frames every FMT: it must be the one this parser reads
    if (!why.empty() || length != kFmtBytes || fmt.format != it->second.format)
      fail(m.offset, "FMT redefines the FMT message itself (length " + std::to_string(length) + ", format \"" +
                         cstr(fmt.format) + "\")" + (why.empty() ? "" : ": " + why));
    return;
  }
  if (why.empty() && it != f_.formats.end() && (it->second.length != length || it->second.format != fmt.format))
    why = "a second FMT redefines it (first " + it->second.name + ", length " + std::to_string(it->second.length) +
          ", at offset " + std::to_string(it->second.offset) + "), from here on";
  if (!why.empty()) return skip_type(fmt, why);
  if (it == f_.formats.end()) f_.formats[type] = fmt;  // else the same layout again
}

void Parser::parameter(const Format& fmt, const Message& m) {
  const Column* n = column(fmt, "Name");
  const Column* v = column(fmt, "Value");
  if (!n || !v) return;
  const std::string key = text(m, *n);
  const double x = value(m, *v);
  const auto [it, fresh] = f_.parameters.emplace(key, x);
  if (!fresh && it->second != x) f_.parameter_changes[key] = x;
}

size_t Parser::framed(size_t pos, std::string* why) const {
  const auto h1 = static_cast<unsigned char>(b_[pos]), h2 = static_cast<unsigned char>(b_[pos + 1]);
  if (h1 != kHead1 || h2 != kHead2) {
    if (why) *why = "no message header (" + hex(h1) + " " + hex(h2) + " instead of 0xA3 0x95)";
    return 0;
  }
  const auto type = static_cast<uint8_t>(b_[pos + 2]);
  if (const auto it = f_.formats.find(type); it != f_.formats.end()) return it->second.length;
  if (const auto it = f_.skipped.find(type); it != f_.skipped.end() && it->second.length >= kHeaderBytes)
    return it->second.length;
  if (why) *why = "a message of type " + std::to_string(type) + ", which no FMT before it defines";
  return 0;
}

// The next offset after pos where a message of a known type starts (or the end of the file).
size_t Parser::resync(size_t pos) const {
  for (size_t p = pos + 1; p + kHeaderBytes <= b_.size(); ++p) {
    const void* hit = std::memchr(b_.data() + p, kHead1, b_.size() - p);
    if (!hit) break;
    p = static_cast<size_t>(static_cast<const char*>(hit) - b_.data());
    if (p + kHeaderBytes <= b_.size() && framed(p, nullptr)) return p;
  }
  return b_.size();
}

void Parser::notes(size_t runs, size_t bytes, size_t first_at, const std::string& first_why) {
  if (runs)
    f_.notes.push_back(where(first_at) + first_why + ": " + std::to_string(bytes) + " bytes in " + std::to_string(runs) +
                       " run(s) that are no message skipped up to the next message header");
  for (const auto& [type, s] : f_.skipped)
    f_.notes.push_back(where(s.offset) + "type " + std::to_string(type) + " (" + cstr(s.name) + ") skipped: " + s.why +
                       "; " + std::to_string(s.count) + " of its messages left out");
}

File Parser::run() {
  size_t pos = 0, runs = 0, garbage = 0, first_garbage = 0;
  std::string first_why;
  while (pos < b_.size()) {
    if (b_.size() - pos < kHeaderBytes) {
      f_.notes.push_back(where(pos) + "a message cut off by the end of the file (" + std::to_string(b_.size() - pos) +
                         " bytes left); discarded");
      break;
    }
    std::string why;
    const size_t length = framed(pos, runs ? nullptr : &why);
    if (!length) {
      if (!runs++) first_garbage = pos, first_why = why;
      const size_t next = resync(pos);
      garbage += next - pos;
      pos = next;
      continue;
    }
    const auto type = static_cast<uint8_t>(b_[pos + 2]);
    const auto fit = f_.formats.find(type);
    const std::string name = fit != f_.formats.end() ? fit->second.name : f_.skipped.at(type).name;
    if (length > b_.size() - pos) {
      f_.notes.push_back(where(pos) + "a " + cstr(name) + " message cut off by the end of the file (" +
                         std::to_string(b_.size() - pos) + " of " + std::to_string(length) + " bytes); discarded");
      break;
    }
    if (fit == f_.formats.end()) {
      ++f_.skipped.at(type).count;
      pos += length;
      continue;
    }
    const Format& fmt = fit->second;
    const Message m{b_.substr(pos + kHeaderBytes, length - kHeaderBytes), pos};
    if (type == kFmtType) format(m);
    else if (fmt.name == "PARM") parameter(fmt, m);
    else if (fmt.name == "MSG") {
      if (const Column* c = column(fmt, "Message")) f_.texts.push_back(text(m, *c));
    }
    f_.messages[type].push_back(m);
    pos += length;
  }
  notes(runs, garbage, first_garbage, first_why);
  return f_;
}

}  // namespace

size_t char_size(char c) {
  switch (c) {
    case 'b': case 'B': case 'M': return 1;
    case 'h': case 'H': case 'c': case 'C': case 'g': return 2;
    case 'i': case 'I': case 'f': case 'e': case 'E': case 'L': case 'n': return 4;
    case 'd': case 'q': case 'Q': return 8;
    case 'N': return 16;
    case 'a': case 'Z': return 64;  // a: int16_t[32]
    default: return 0;
  }
}

File read(std::string_view bytes, const std::string& name) { return Parser(bytes, name).run(); }

const Format* find(const File& f, const std::string& name) {
  for (const auto& [type, fmt] : f.formats)
    if (fmt.name == name) return &fmt;
  return nullptr;
}

const Column* column(const Format& fmt, const std::string& name) {
  for (const auto& c : fmt.columns)
    if (c.name == name) return &c;
  return nullptr;
}

double value(const Message& m, const Column& c) {
  const std::string_view b = m.body;
  const size_t at = c.offset;
  switch (c.type) {
    case 'b': return le_as<int8_t>(b, at);
    case 'B': case 'M': return le_as<uint8_t>(b, at);
    case 'h': return le_as<int16_t>(b, at);
    case 'H': return le_as<uint16_t>(b, at);
    case 'i': return le_as<int32_t>(b, at);
    case 'I': return le_as<uint32_t>(b, at);
    case 'f': return le_as<float>(b, at);
    case 'd': return le_as<double>(b, at);
    case 'q': return static_cast<double>(le_as<int64_t>(b, at));
    case 'Q': return static_cast<double>(le_as<uint64_t>(b, at));
    case 'c': return le_as<int16_t>(b, at) * 0.01;
    case 'C': return le_as<uint16_t>(b, at) * 0.01;
    case 'e': return le_as<int32_t>(b, at) * 0.01;
    case 'E': return le_as<uint32_t>(b, at) * 0.01;
    case 'L': return le_as<int32_t>(b, at) * 1e-7;
    case 'g': return half_to_double(le_as<uint16_t>(b, at));
    default: return NAN;  // text and arrays have no single value
  }
}

std::string text(const Message& m, const Column& c) {
  const size_t n = char_size(c.type);
  return cstr(m.body.substr(c.offset, n));
}

}  // namespace ironcal::app::dataflash
