#pragma once
// Small parsing helpers shared by the readers (internal to pipeline/io).
#include <charconv>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

namespace roomtrace::io {

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

// Splits on whitespace into views of `line` (no allocation beyond the vector's reuse).
inline void split_ws(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t i = 0, n = line.size();
  while (i < n) {
    while (i < n && is_space(line[i])) ++i;
    std::size_t j = i;
    while (j < n && !is_space(line[j])) ++j;
    if (j > i) out.emplace_back(line.data() + i, j - i);
    i = j;
  }
}

inline bool parse_double(std::string_view s, double& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

inline bool parse_u64(std::string_view s, std::uint64_t& v) {
  auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

inline std::string lower(std::string_view s) {
  std::string o(s);
  for (auto& c : o) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  return o;
}

inline std::string shown(std::string_view s) {  // a token quoted for an error, cut to 40 chars
  std::string o(s.substr(0, 40));
  for (auto& c : o)
    if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126) c = '?';
  return "'" + o + (s.size() > 40 ? "...'" : "'");
}

}  // namespace roomtrace::io
