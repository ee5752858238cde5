// XYZ / PTS / TXT: whitespace-separated columns, '#' comments, an optional PTS count line.
#include <cctype>
#include <cmath>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace {

std::vector<std::string> names_from(std::string_view s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (is_space(c) || c == ',') {
      if (!cur.empty()) out.push_back(cur), cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

std::vector<std::string> default_columns(std::size_t n) {
  std::vector<std::string> c = {"x", "y", "z"};
  if (n == 4) c.push_back("intensity");
  else if (n == 6) c.insert(c.end(), {"r", "g", "b"});
  else if (n == 7) c.insert(c.end(), {"intensity", "r", "g", "b"});
  else
    for (std::size_t i = 3; i < n; ++i) c.push_back("col" + std::to_string(i));
  return c;
}

// Header comment like "# x y z r g b label instance | notes": names only if x, y, z are among them.
std::vector<std::string> header_columns(std::string_view comment) {
  comment.remove_prefix(comment.find_first_not_of("#/ \t") == std::string_view::npos
                            ? comment.size()
                            : comment.find_first_not_of("#/ \t"));
  if (auto bar = comment.find('|'); bar != std::string_view::npos) comment = comment.substr(0, bar);
  std::vector<std::string> n;
  for (auto& t : names_from(comment)) {  // leading identifiers only: "x y z r g b (m, notes)"
    bool ident = !t.empty() && !std::isdigit(static_cast<unsigned char>(t[0]));
    for (char c : t) ident = ident && (std::isalnum(static_cast<unsigned char>(c)) || c == '_');
    if (!ident) break;
    n.push_back(t);
  }
  int xyz = 0;
  for (auto& s : n) xyz += (lower(s) == "x") + (lower(s) == "y") + (lower(s) == "z");
  return xyz == 3 ? n : std::vector<std::string>{};
}

}  // namespace

PointCloud read_text(std::FILE* f, const std::string& name, const ReadOptions& opt, bool pts) {
  ByteReader r(f, name);
  r.on_read = opt.on_bytes;
  PointCloud cloud;
  if (opt.offset) cloud.set_offset(*opt.offset);
  std::vector<std::string> cols = names_from(opt.columns);
  bool explicit_cols = !cols.empty();
  std::vector<AttrSlot> slots;
  std::vector<int> attr_index;
  std::vector<std::string_view> tok;
  std::string_view line;
  bool first_data = true, any_line = false;
  std::uint64_t promised = 0;
  bool have_count = false;
  double v[3];

  auto setup = [&](std::size_t ntok) {
    if (cols.empty()) cols = default_columns(ntok);
    slots.clear();
    attr_index.clear();
    bool seen[3] = {false, false, false};
    for (auto& c : cols) {
      AttrSlot s = canonical_attribute(c);
      if (c == "_" || c == "skip") s.name.clear(), s.axis = -2;
      slots.push_back(s);
      if (s.axis >= 0) seen[s.axis] = true;
      if (s.axis == -1) {
        Attribute& a = cloud.attribute(s.name, s.components);
        attr_index.push_back(cloud.index_of(a.name));
      } else {
        attr_index.push_back(-1);
      }
    }
    if (!seen[0] || !seen[1] || !seen[2])
      throw InputError(name + ": column map " + shown(opt.columns) + " lacks x, y or z");
  };

  while (r.getline(line, opt.max_line)) {
    any_line = true;
    std::size_t p = 0;
    while (p < line.size() && is_space(line[p])) ++p;
    if (p == line.size()) continue;
    if (line[p] == '#' || (line[p] == '/' && p + 1 < line.size() && line[p + 1] == '/')) {
      if (first_data && !explicit_cols && cols.empty()) cols = header_columns(line.substr(p));
      continue;
    }
    split_ws(line, tok);
    if (first_data) {
      std::uint64_t n;
      if (tok.size() == 1 && parse_u64(tok[0], n)) {  // PTS count line
        promised = n;
        have_count = true;
        continue;
      }
      if (pts && !have_count) r.fail("PTS file must start with the point count, got " + shown(line));
      setup(tok.size());
      first_data = false;
    }
    if (tok.size() < slots.size())
      r.fail("expected " + std::to_string(slots.size()) + " columns, got " + std::to_string(tok.size()));
    bool finite = true;
    for (std::size_t i = 0; i < slots.size(); ++i) {
      if (slots[i].axis < 0) continue;
      if (!parse_double(tok[i], v[slots[i].axis])) r.fail("not a number in column " + std::to_string(i + 1) + ": " + shown(tok[i]));
      finite = finite && std::isfinite(v[slots[i].axis]);
    }
    if (!finite) {
      ++cloud.dropped_nonfinite;
      continue;
    }
    cloud.add_world(v[0], v[1], v[2]);
    auto& attrs = cloud.attributes_mut();
    for (auto& a : attrs) a.data.resize(a.data.size() + a.components, 0.f);
    for (std::size_t i = 0; i < slots.size(); ++i) {
      if (attr_index[i] < 0) continue;
      double x;
      if (!parse_double(tok[i], x)) r.fail("not a number in column " + std::to_string(i + 1) + ": " + shown(tok[i]));
      Attribute& a = attrs[attr_index[i]];
      a.data[a.data.size() - a.components + slots[i].component] = static_cast<float>(x);
    }
  }
  if (!any_line) throw InputError(name + ": empty file");
  if (have_count && cloud.size() + cloud.dropped_nonfinite != promised)
    throw InputError(name + ": count line promises " + std::to_string(promised) + " points, file has " +
                     std::to_string(cloud.size() + cloud.dropped_nonfinite));
  return cloud;
}

}  // namespace roomtrace::io
