// DataFlash message parser. Each message's length comes from its FMT, which is checked against the
// sizes of its format characters, and against the file before the body is read, so no input reads
// out of bounds. As in the ULog reader, a message cut off by the end of the file is discarded with
// a warning; everything else inconsistent is an InputError naming its offset.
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
    fmt.columns = layout(0, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
    f_.formats[kFmtType] = fmt;
  }
  File run();

 private:
  [[noreturn]] void fail(size_t off, const std::string& msg) const {
    throw InputError(name_ + ":" + std::to_string(off) + ": " + msg);
  }
  std::vector<Column> layout(size_t off, const std::string& name, const std::string& format,
                             const std::string& labels) const;
  void format(const Message& m);
  void parameter(const Format& fmt, const Message& m);

  std::string_view b_;
  std::string name_;
  File f_;
};

std::vector<Column> Parser::layout(size_t off, const std::string& name, const std::string& format,
                                   const std::string& labels) const {
  std::vector<std::string> names(1);
  for (char c : labels) {
    if (c == ',') names.emplace_back();
    else names.back().push_back(c);
  }
  if (labels.empty()) names.clear();
  if (names.size() != format.size())
    fail(off, "FMT of " + name + ": " + std::to_string(format.size()) + " format characters but " +
                  std::to_string(names.size()) + " column names");
  std::vector<Column> cols;
  size_t at = 0;
  for (size_t i = 0; i < format.size(); ++i) {
    const size_t n = char_size(format[i]);
    if (!n) fail(off, "FMT of " + name + ": unknown format character '" + cstr(format.substr(i, 1)) + "' (column " + names[i] + ")");
    cols.push_back({names[i], format[i], at});
    at += n;
  }
  return cols;
}

void Parser::format(const Message& m) {
  const Format& ff = f_.formats.at(kFmtType);
  const auto type = static_cast<uint8_t>(value(m, ff.columns[0]));
  const auto length = static_cast<size_t>(value(m, ff.columns[1]));
  Format fmt{type, length, text(m, ff.columns[2]), text(m, ff.columns[3]), {}, m.offset};
  fmt.columns = layout(m.offset, fmt.name, fmt.format, text(m, ff.columns[4]));
  size_t body = 0;
  for (char c : fmt.format) body += char_size(c);
  if (length != kHeaderBytes + body)
    fail(m.offset, "FMT of " + fmt.name + " (type " + std::to_string(type) + ") gives length " + std::to_string(length) +
                       " but its format \"" + fmt.format + "\" needs " + std::to_string(kHeaderBytes + body));
  const auto it = f_.formats.find(type);
  if (it != f_.formats.end() && (it->second.length != length || it->second.format != fmt.format))
    fail(m.offset, "FMT redefines type " + std::to_string(type) + " (" + it->second.name + ", length " +
                       std::to_string(it->second.length) + ") as " + fmt.name + ", length " + std::to_string(length));
  if (it == f_.formats.end() || type != kFmtType) f_.formats[type] = fmt;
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

File Parser::run() {
  size_t pos = 0;
  while (pos < b_.size()) {
    if (b_.size() - pos < kHeaderBytes) {
      f_.warnings.push_back(name_ + ":" + std::to_string(pos) + ": a message cut off by the end of the file (" +
                            std::to_string(b_.size() - pos) + " bytes left); discarded");
      break;
    }
    const auto h1 = static_cast<unsigned char>(b_[pos]), h2 = static_cast<unsigned char>(b_[pos + 1]);
    if (h1 != kHead1 || h2 != kHead2)
      fail(pos, "no message header here (" + hex(h1) + " " + hex(h2) + " instead of 0xA3 0x95)");
    const auto type = static_cast<uint8_t>(b_[pos + 2]);
    const auto it = f_.formats.find(type);
    if (it == f_.formats.end()) fail(pos, "message of type " + std::to_string(type) + " has no FMT before it");
    const Format& fmt = it->second;
    if (fmt.length > b_.size() - pos) {
      f_.warnings.push_back(name_ + ":" + std::to_string(pos) + ": a " + fmt.name + " message cut off by the end of the file (" +
                            std::to_string(b_.size() - pos) + " of " + std::to_string(fmt.length) + " bytes); discarded");
      break;
    }
    const Message m{b_.substr(pos + kHeaderBytes, fmt.length - kHeaderBytes), pos};
    if (type == kFmtType) format(m);
    else if (fmt.name == "PARM") parameter(fmt, m);
    else if (fmt.name == "MSG") {
      if (const Column* c = column(fmt, "Message")) f_.texts.push_back(text(m, *c));
    }
    f_.messages[type].push_back(m);
    pos += fmt.length;
  }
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
