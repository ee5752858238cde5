// PCD v0.7 reader: ascii, binary, binary_compressed (LZF). VIEWPOINT gives the scan origin.
#include <lzf.h>

#include <cmath>
#include <cstring>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace {

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  std::size_t offset = 0;  // within a binary record
};

double decode(const char* p, const Field& f) {
  switch (f.type) {
    case 'F':
      if (f.size == 4) { float v; std::memcpy(&v, p, 4); return v; }
      if (f.size == 8) { double v; std::memcpy(&v, p, 8); return v; }
      break;
    case 'I':
      if (f.size == 1) return static_cast<std::int8_t>(*p);
      if (f.size == 2) { std::int16_t v; std::memcpy(&v, p, 2); return v; }
      if (f.size == 4) { std::int32_t v; std::memcpy(&v, p, 4); return v; }
      if (f.size == 8) { std::int64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      break;
    case 'U':
      if (f.size == 1) return static_cast<std::uint8_t>(*p);
      if (f.size == 2) { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
      if (f.size == 4) { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
      if (f.size == 8) { std::uint64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      break;
  }
  return 0;
}

}  // namespace

PointCloud read_pcd(std::FILE* file, const std::string& name, const ReadOptions& opt) {
  ByteReader r(file, name);
  r.on_read = opt.on_bytes;
  std::vector<Field> fields;
  std::uint64_t width = 0, height = 1, points = 0;
  bool have_points = false, have_viewpoint = false;
  double vp[7] = {0, 0, 0, 1, 0, 0, 0};
  std::string data;
  std::string_view line;
  std::vector<std::string_view> tok;
  bool any = false;
  while (data.empty()) {
    if (!r.getline(line, opt.max_line)) {
      if (!any) throw InputError(name + ": empty file");
      r.fail("header ends before DATA");
    }
    any = true;
    split_ws(line, tok);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string key = lower(tok[0]);
    auto need_n = [&](std::size_t n) {
      if (tok.size() - 1 != n)
        r.fail(std::string(tok[0]) + " has " + std::to_string(tok.size() - 1) + " values, expected " + std::to_string(n));
    };
    if (key == "version") continue;
    if (key == "fields" || key == "columns") {
      fields.clear();
      for (std::size_t i = 1; i < tok.size(); ++i) fields.push_back(Field{std::string(tok[i])});
    } else if (key == "size") {
      need_n(fields.size());
      for (std::size_t i = 0; i < fields.size(); ++i) {
        std::uint64_t s;
        if (!parse_u64(tok[i + 1], s) || (s != 1 && s != 2 && s != 4 && s != 8)) r.fail("bad SIZE " + shown(tok[i + 1]));
        fields[i].size = static_cast<int>(s);
      }
    } else if (key == "type") {
      need_n(fields.size());
      for (std::size_t i = 0; i < fields.size(); ++i) {
        if (tok[i + 1].size() != 1 || std::string_view("FIU").find(tok[i + 1][0]) == std::string_view::npos)
          r.fail("unknown TYPE " + shown(tok[i + 1]) + " (expected F, I or U)");
        fields[i].type = tok[i + 1][0];
      }
    } else if (key == "count") {
      need_n(fields.size());
      for (std::size_t i = 0; i < fields.size(); ++i) {
        std::uint64_t c;
        if (!parse_u64(tok[i + 1], c) || c == 0 || c > 4096) r.fail("bad COUNT " + shown(tok[i + 1]));
        fields[i].count = static_cast<int>(c);
      }
    } else if (key == "width") {
      need_n(1);
      if (!parse_u64(tok[1], width)) r.fail("bad WIDTH " + shown(tok[1]));
    } else if (key == "height") {
      need_n(1);
      if (!parse_u64(tok[1], height)) r.fail("bad HEIGHT " + shown(tok[1]));
    } else if (key == "viewpoint") {
      need_n(7);
      for (int i = 0; i < 7; ++i)
        if (!parse_double(tok[i + 1], vp[i])) r.fail("bad VIEWPOINT value " + shown(tok[i + 1]));
      have_viewpoint = true;
    } else if (key == "points") {
      need_n(1);
      if (!parse_u64(tok[1], points)) r.fail("bad POINTS " + shown(tok[1]));
      have_points = true;
    } else if (key == "data") {
      need_n(1);
      data = lower(tok[1]);
      if (data != "ascii" && data != "binary" && data != "binary_compressed") r.fail("unknown DATA " + shown(tok[1]));
    } else {
      r.fail("unknown header keyword " + shown(tok[0]));
    }
  }
  if (fields.empty()) r.fail("no FIELDS in the header");
  if (!have_points) points = width * height;
  if (width * height != points) r.fail("WIDTH x HEIGHT (" + std::to_string(width * height) + ") != POINTS (" + std::to_string(points) + ")");

  PointCloud cloud;
  if (opt.offset) cloud.set_offset(*opt.offset);
  if (have_viewpoint) cloud.origin = Vec3d{vp[0], vp[1], vp[2]};

  // Map fields to axes / attributes; "rgb"/"rgba" packed into one 4-byte value.
  struct Slot { int axis = -1; int attr = -1; int comp = 0; bool packed_rgb = false; };
  std::vector<Slot> slots(fields.size());
  std::size_t step = 0;
  bool seen[3] = {false, false, false};
  for (std::size_t i = 0; i < fields.size(); ++i) {
    fields[i].offset = step;
    step += static_cast<std::size_t>(fields[i].size) * fields[i].count;
    const std::string n = lower(fields[i].name);
    if (n == "_") continue;
    if ((n == "rgb" || n == "rgba") && fields[i].size == 4) {
      Attribute& a = cloud.attribute("rgb", 3);
      slots[i].attr = cloud.index_of(a.name);
      slots[i].packed_rgb = true;
      continue;
    }
    AttrSlot s = canonical_attribute(fields[i].name);
    if (s.axis >= 0) {
      slots[i].axis = s.axis;
      seen[s.axis] = true;
    } else {
      Attribute& a = cloud.attribute(s.name, s.components);
      slots[i].attr = cloud.index_of(a.name);
      slots[i].comp = s.component;
    }
  }
  if (!seen[0] || !seen[1] || !seen[2]) r.fail("FIELDS lack x, y or z");

  std::vector<double> vals(fields.size());
  auto push = [&]() {
    double p[3] = {0, 0, 0};
    for (std::size_t i = 0; i < fields.size(); ++i)
      if (slots[i].axis >= 0) p[slots[i].axis] = vals[i];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      ++cloud.dropped_nonfinite;
      return;
    }
    cloud.add_world(p[0], p[1], p[2]);
    auto& attrs = cloud.attributes_mut();
    for (auto& a : attrs) a.data.resize(a.data.size() + a.components, 0.f);
    for (std::size_t i = 0; i < fields.size(); ++i) {
      if (slots[i].attr < 0) continue;
      Attribute& a = attrs[slots[i].attr];
      float* d = &a.data[a.data.size() - a.components];
      if (slots[i].packed_rgb) {
        std::uint32_t u;
        if (fields[i].type == 'F') { float fv = static_cast<float>(vals[i]); std::memcpy(&u, &fv, 4); }
        else u = static_cast<std::uint32_t>(vals[i]);
        d[0] = (u >> 16) & 0xff, d[1] = (u >> 8) & 0xff, d[2] = u & 0xff;
      } else {
        d[slots[i].comp] = static_cast<float>(vals[i]);
      }
    }
  };
  // Refuse up front a header that promises more than the file holds (binary_compressed: its
  // block's size is checked below, before it is read).
  if (auto left = r.bytes_left(); left && data != "binary_compressed") {
    const std::uint64_t per = data == "binary" ? step : 2 * fields.size();  // an ASCII value takes at least "0 "
    if (per > 0 && points > (*left + (data == "ascii" ? 1 : 0)) / per)
      r.fail_at_byte("truncated: header promises " + std::to_string(points) + " points (" + (data == "ascii" ? "at least " : "") +
                     std::to_string(points * per) + " bytes) but only " + std::to_string(*left) + " bytes follow the header");
  }
  if (opt.on_header) opt.on_header(points);
  if (opt.header_only) return cloud;
  if (!opt.on_points) cloud.reserve(r.reserve_hint(points, data == "binary" ? step : data == "ascii" ? 2 * fields.size() : 1));

  if (data == "ascii") {
    std::size_t per = 0;
    for (auto& f : fields) per += f.count;
    for (std::uint64_t k = 0; k < points; ++k) {
      if (!r.getline(line, opt.max_line)) r.fail("truncated: header promises " + std::to_string(points) + " points, file has " + std::to_string(k));
      split_ws(line, tok);
      if (tok.size() < per) r.fail("expected " + std::to_string(per) + " values, got " + std::to_string(tok.size()));
      std::size_t t = 0;
      for (std::size_t i = 0; i < fields.size(); ++i) {
        if (!parse_double(tok[t], vals[i])) r.fail("not a number: " + shown(tok[t]));
        t += fields[i].count;
      }
      push();
    }
    return cloud;
  }

  if (data == "binary") {
    const std::size_t batch = std::max<std::size_t>(1, (1u << 20) / step);
    std::uint64_t k = 0;
    while (k < points) {
      std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(batch, points - k));
      std::size_t have = std::min(r.fill(want * step) / step, want);
      if (have == 0)
        r.fail_at_byte("truncated: header promises " + std::to_string(points) + " points, file has " + std::to_string(k));
      for (std::size_t j = 0; j < have; ++j) {
        const char* rec = r.data() + j * step;
        for (std::size_t i = 0; i < fields.size(); ++i) vals[i] = decode(rec + fields[i].offset, fields[i]);
        push();
      }
      r.consume(have * step);
      k += have;
      hand_on_points(cloud, opt);
    }
    return cloud;
  }

  // binary_compressed: two uint32 sizes, then one LZF block holding the fields one after another.
  if (r.fill(8) < 8) r.fail_at_byte("truncated: missing binary_compressed sizes");
  std::uint32_t csize, usize;
  std::memcpy(&csize, r.data(), 4);
  std::memcpy(&usize, r.data() + 4, 4);
  r.consume(8);
  if (static_cast<std::uint64_t>(usize) != points * step)
    r.fail_at_byte("binary_compressed: uncompressed size " + std::to_string(usize) + " != POINTS x point size " +
                   std::to_string(points * step));
  // LZF expands at most ~90x: a larger claim is a corrupt or hostile header (zip-bomb guard).
  if (static_cast<std::uint64_t>(usize) > 100ull * csize + 64)
    r.fail_at_byte("binary_compressed: claims " + std::to_string(usize) + " bytes from " + std::to_string(csize) +
                   " compressed, more than LZF can expand");
  if (auto left = r.bytes_left(); left && *left < csize)
    r.fail_at_byte("truncated: compressed block of " + std::to_string(csize) + " bytes, file has " + std::to_string(*left));
  if (r.fill(csize) < csize) r.fail_at_byte("truncated: compressed block of " + std::to_string(csize) + " bytes");
  std::vector<char> raw(usize);
  if (usize > 0) {
    unsigned got = lzf_decompress(r.data(), csize, raw.data(), usize);
    if (got != usize) r.fail_at_byte("binary_compressed: corrupt LZF data");
  }
  r.consume(csize);
  std::vector<std::size_t> base(fields.size());
  for (std::size_t i = 0, o = 0; i < fields.size(); ++i) {
    base[i] = o;
    o += static_cast<std::size_t>(points) * fields[i].size * fields[i].count;
  }
  for (std::uint64_t k = 0; k < points; ++k) {
    for (std::size_t i = 0; i < fields.size(); ++i)
      vals[i] = decode(raw.data() + base[i] + k * fields[i].size * fields[i].count, fields[i]);
    push();
  }
  return cloud;
}

}  // namespace roomtrace::io
