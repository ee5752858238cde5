// E57 (ASTM E2807) reader: checked pages, the XML tree (pugixml), compressed-vector
// sections decoded packet by packet into the cloud. Only the fields we keep are unpacked.
#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <memory>
#include <pugixml.hpp>

#include "pipeline/core/error.hpp"
#include "pipeline/io/e57_format.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace e57 {

namespace {
struct CrcTable {
  std::uint32_t t[8][256];
  CrcTable() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ ((c & 1) ? 0x82F63B78u : 0);
      t[0][i] = c;
    }
    for (int s = 1; s < 8; ++s)
      for (int i = 0; i < 256; ++i) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xff];
  }
};

std::uint32_t crc_soft(const std::uint8_t* p, std::size_t n) {
  static const CrcTable T;
  std::uint32_t c = 0xFFFFFFFFu;
  while (n >= 8) {
    std::uint64_t w;
    std::memcpy(&w, p, 8);
    w ^= c;
    c = T.t[7][w & 0xff] ^ T.t[6][(w >> 8) & 0xff] ^ T.t[5][(w >> 16) & 0xff] ^ T.t[4][(w >> 24) & 0xff] ^
        T.t[3][(w >> 32) & 0xff] ^ T.t[2][(w >> 40) & 0xff] ^ T.t[1][(w >> 48) & 0xff] ^ T.t[0][w >> 56];
    p += 8, n -= 8;
  }
  while (n--) c = (c >> 8) ^ T.t[0][(c ^ *p++) & 0xff];
  return ~c;
}

#if defined(__x86_64__)
__attribute__((target("sse4.2"))) std::uint32_t crc_hw(const std::uint8_t* p, std::size_t n) {
  std::uint64_t c = 0xFFFFFFFFu;
  while (n >= 8) {
    std::uint64_t w;
    std::memcpy(&w, p, 8);
    c = __builtin_ia32_crc32di(c, w);
    p += 8, n -= 8;
  }
  std::uint32_t c32 = static_cast<std::uint32_t>(c);
  while (n--) c32 = __builtin_ia32_crc32qi(c32, *p++);
  return ~c32;
}
#endif
}  // namespace

std::uint32_t crc32c(const void* data, std::size_t n) {
  const auto* p = static_cast<const std::uint8_t*>(data);
#if defined(__x86_64__)
  static const bool hw = __builtin_cpu_supports("sse4.2");
  if (hw) return crc_hw(p, n);
#endif
  return crc_soft(p, n);
}

}  // namespace e57

namespace {
using namespace e57;

template <class V>
V get(const std::uint8_t* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}

// Logical bytes of the file, read through a cache of checked pages.
class Pager {
 public:
  Pager(std::FILE* f, std::string name) : f_(f), name_(std::move(name)) {
    struct stat st{};
    const int fd = fileno(f);
    if (fd >= 0 && fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) {
      size_ = static_cast<std::uint64_t>(st.st_size);
    } else {  // fmemopen (fuzzing) and the like
      if (fseeko(f, 0, SEEK_END) == 0) size_ = static_cast<std::uint64_t>(std::max<off_t>(0, ftello(f)));
    }
  }
  const std::string& name() const { return name_; }
  std::uint64_t size() const { return size_; }
  std::uint64_t pages() const { return pages_; }
  void set_pages(std::uint64_t n) { pages_ = n; }
  std::function<void(std::uint64_t)> on_read;  // bytes read so far (ReadOptions::on_bytes)

  [[noreturn]] void fail(std::uint64_t phys, const std::string& what) const {
    throw InputError(name_ + ": byte " + std::to_string(phys) + ": " + what);
  }

  // Copies n logical bytes starting at logical offset `at`.
  void read(std::uint64_t at, void* dst, std::size_t n) {
    auto* out = static_cast<std::uint8_t*>(dst);
    while (n > 0) {
      const std::uint64_t page = at / kLogical;
      if (page < first_ || page >= first_ + count_) load(page, to_physical(at));
      const std::uint64_t in = (page - first_) * kLogical + at % kLogical;
      const std::size_t take = static_cast<std::size_t>(std::min<std::uint64_t>(n, count_ * kLogical - in));
      std::memcpy(out, buf_.data() + in, take);
      out += take, at += take, n -= take;
    }
  }

 private:
  void load(std::uint64_t page, std::uint64_t wanted_phys) {
    if (page >= pages_) fail(wanted_phys, "truncated: reading past the end of the file (" + std::to_string(pages_) + " pages)");
    const std::uint64_t n = std::min<std::uint64_t>(kChunk, pages_ - page);
    raw_.resize(n * kPage);
    buf_.resize(n * kLogical);
    count_ = 0;
    if (fseeko(f_, static_cast<off_t>(page * kPage), SEEK_SET) != 0) fail(page * kPage, "cannot seek");
    const std::size_t got = std::fread(raw_.data(), 1, n * kPage, f_);
    if (got < n * kPage) fail(page * kPage + got, "truncated: the file ends inside a page");
    read_ += got;
    if (on_read) on_read(read_);
    for (std::uint64_t k = 0; k < n; ++k) {
      const std::uint8_t* p = raw_.data() + k * kPage;
      const std::uint32_t want = get<std::uint32_t>(p + kLogical);
      if (crc32c(p, kLogical) != __builtin_bswap32(want))
        fail((page + k) * kPage, "page " + std::to_string(page + k) + ": CRC-32C checksum mismatch (a damaged or not an E57 file)");
      std::memcpy(buf_.data() + k * kLogical, p, kLogical);
    }
    first_ = page;
    count_ = n;
  }
  static constexpr std::uint64_t kChunk = 128;
  std::FILE* f_;
  std::string name_;
  std::uint64_t size_ = 0, pages_ = 0, first_ = 0, count_ = 0, read_ = 0;
  std::vector<std::uint8_t> raw_, buf_;
};

// ----- the XML tree -----

std::string path_of(const pugi::xml_node& n) {
  std::string p;
  for (pugi::xml_node c = n; c && c.parent() && c.parent().type() != pugi::node_document; c = c.parent()) {
    std::string part = c.name();
    const pugi::xml_node par = c.parent();
    if (std::strcmp(par.attribute("type").value(), "Vector") == 0) {
      int k = 0;
      for (pugi::xml_node s = par.first_child(); s && s != c; s = s.next_sibling())
        if (s.type() == pugi::node_element) ++k;
      part = std::to_string(k);
    }
    p = "/" + part + p;
  }
  return p.empty() ? "/" : p;
}

struct Xml {
  const std::string& file;
  [[noreturn]] void fail(const pugi::xml_node& n, const std::string& what) const {
    throw InputError(file + ": XML " + path_of(n) + ": " + what);
  }
  std::string type(const pugi::xml_node& n) const { return n.attribute("type").value(); }
  double number(const pugi::xml_node& n) const {
    const std::string t = type(n);
    const std::string text = n.child_value();
    char* end = nullptr;
    errno = 0;
    double v = 0;
    if (t == "Float") {
      v = text.empty() ? 0.0 : std::strtod(text.c_str(), &end);
    } else if (t == "Integer" || t == "ScaledInteger") {
      const long long i = text.empty() ? 0 : std::strtoll(text.c_str(), &end, 10);
      v = static_cast<double>(i);
      if (t == "ScaledInteger") v = v * attr_double(n, "scale", 1.0) + attr_double(n, "offset", 0.0);
    } else {
      fail(n, "expected a number (Float, Integer or ScaledInteger), found type '" + t + "'");
    }
    if (end && (*end != '\0' && !std::isspace(static_cast<unsigned char>(*end)))) fail(n, "'" + text + "' is not a number");
    if (!std::isfinite(v)) fail(n, "'" + text + "' is not a finite number");
    return v;
  }
  double number_or(const pugi::xml_node& parent, const char* child, double dflt) const {
    pugi::xml_node c = parent.child(child);
    return c ? number(c) : dflt;
  }
  double attr_double(const pugi::xml_node& n, const char* a, double dflt) const {
    pugi::xml_attribute at = n.attribute(a);
    if (!at) return dflt;
    char* end = nullptr;
    const double v = std::strtod(at.value(), &end);
    if (end == at.value() || !std::isfinite(v)) fail(n, std::string("attribute ") + a + "='" + at.value() + "' is not a number");
    return v;
  }
  std::int64_t attr_int(const pugi::xml_node& n, const char* a, std::int64_t dflt) const {
    pugi::xml_attribute at = n.attribute(a);
    if (!at) return dflt;
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(at.value(), &end, 10);
    if (end == at.value() || errno == ERANGE) fail(n, std::string("attribute ") + a + "='" + at.value() + "' is not an integer");
    return v;
  }
  std::uint64_t attr_uint(const pugi::xml_node& n, const char* a) const {
    pugi::xml_attribute at = n.attribute(a);
    if (!at) fail(n, std::string("attribute ") + a + " is missing");
    char* end = nullptr;
    errno = 0;
    const char* s = at.value();
    while (*s == ' ') ++s;
    if (*s == '-') fail(n, std::string("attribute ") + a + "='" + at.value() + "' is negative");
    const unsigned long long v = std::strtoull(s, &end, 10);
    if (end == s || errno == ERANGE) fail(n, std::string("attribute ") + a + "='" + at.value() + "' is not an integer");
    return v;
  }
};

// One field of a compressed vector's prototype, in bytestream order.
struct Field {
  enum Kind { f32, f64, integer, scaled } kind = f64;
  std::string name;
  int bits = 0;
  std::int64_t min = 0, max = 0;
  double scale = 1, offset = 0;
  double lo() const { return kind == scaled ? min * scale + offset : static_cast<double>(min); }
  double hi() const { return kind == scaled ? max * scale + offset : static_cast<double>(max); }
};

enum Role { X, Y, Z, RANGE, AZ, EL, CART_INVALID, SPH_INVALID, INTENSITY, RED, GREEN, BLUE, ROW, COL, NROLES };
const char* kRoleNames[NROLES] = {"cartesianX", "cartesianY", "cartesianZ", "sphericalRange", "sphericalAzimuth",
                                  "sphericalElevation", "cartesianInvalidState", "sphericalInvalidState", "intensity",
                                  "colorRed", "colorGreen", "colorBlue", "rowIndex", "columnIndex"};

struct ScanDesc {
  int index = 0;
  std::string name, guid, xml_path;
  std::uint64_t records = 0, file_offset = 0;
  pugi::xml_node points;
  std::vector<Field> fields;
  std::array<int, NROLES> role{};  // field index or -1
  bool spherical = false, has_pose = false;
  std::array<double, 4> q{1, 0, 0, 0};
  Vec3d t{0, 0, 0};
  double imin = 0, imax = 1, cmin[3] = {0, 0, 0}, cmax[3] = {255, 255, 255};
  bool inorm = false, cnorm = false;
};

void parse_prototype(const Xml& x, const pugi::xml_node& n, const std::string& prefix, std::vector<Field>& out) {
  for (pugi::xml_node c : n.children()) {
    if (c.type() != pugi::node_element) continue;
    const std::string t = x.type(c);
    Field f;
    f.name = prefix + c.name();
    if (t == "Structure") {
      parse_prototype(x, c, f.name + "/", out);
      continue;
    }
    if (t == "Float") {
      const std::string prec = c.attribute("precision").value();
      if (prec.empty() || prec == "double") f.kind = Field::f64, f.bits = 64;
      else if (prec == "single") f.kind = Field::f32, f.bits = 32;
      else x.fail(c, "unknown Float precision '" + prec + "' (single or double)");
    } else if (t == "Integer" || t == "ScaledInteger") {
      f.kind = t == "Integer" ? Field::integer : Field::scaled;
      f.min = x.attr_int(c, "minimum", INT64_MIN);
      f.max = x.attr_int(c, "maximum", INT64_MAX);
      if (f.max < f.min) x.fail(c, "maximum " + std::to_string(f.max) + " below minimum " + std::to_string(f.min));
      f.bits = bits_for_range(f.min, f.max);
      if (f.kind == Field::scaled) {
        f.scale = x.attr_double(c, "scale", 1.0), f.offset = x.attr_double(c, "offset", 0.0);
        if (f.scale == 0) x.fail(c, "scale is 0");
      }
    } else if (t == "String") {
      x.fail(c, "String fields in a point prototype are not supported");
    } else {
      x.fail(c, "unknown field type '" + t + "' (Float, Integer, ScaledInteger, String or Structure)");
    }
    out.push_back(f);
  }
}

std::vector<ScanDesc> parse_scans(const Xml& x, const pugi::xml_node& root) {
  std::vector<ScanDesc> out;
  pugi::xml_node data3d = root.child("data3D");
  if (!data3d) return out;  // a file of images only
  if (x.type(data3d) != "Vector") x.fail(data3d, "expected type Vector");
  int k = 0;
  for (pugi::xml_node s : data3d.children()) {
    if (s.type() != pugi::node_element) continue;
    ScanDesc d;
    d.index = k++;
    d.xml_path = path_of(s);
    d.name = s.child("name").child_value();
    d.guid = s.child("guid").child_value();
    d.points = s.child("points");
    if (!d.points) x.fail(s, "no points element");
    if (x.type(d.points) != "CompressedVector") x.fail(d.points, "expected type CompressedVector, found '" + x.type(d.points) + "'");
    d.file_offset = x.attr_uint(d.points, "fileOffset");
    d.records = x.attr_uint(d.points, "recordCount");
    pugi::xml_node proto = d.points.child("prototype");
    if (!proto) x.fail(d.points, "no prototype");
    if (x.type(proto) != "Structure") x.fail(proto, "expected type Structure");
    parse_prototype(x, proto, "", d.fields);
    d.role.fill(-1);
    for (std::size_t i = 0; i < d.fields.size(); ++i)
      for (int r = 0; r < NROLES; ++r)
        if (d.fields[i].name == kRoleNames[r]) d.role[r] = static_cast<int>(i);
    const bool cart = d.role[X] >= 0 && d.role[Y] >= 0 && d.role[Z] >= 0;
    const bool sph = d.role[RANGE] >= 0 && d.role[AZ] >= 0 && d.role[EL] >= 0;
    if (!cart && !sph) x.fail(proto, "neither cartesianX/Y/Z nor sphericalRange/Azimuth/Elevation");
    d.spherical = !cart;
    if (pugi::xml_node pose = s.child("pose")) {
      d.has_pose = true;
      if (pugi::xml_node r = pose.child("rotation")) {
        d.q = {x.number_or(r, "w", 1), x.number_or(r, "x", 0), x.number_or(r, "y", 0), x.number_or(r, "z", 0)};
        const double n = std::sqrt(d.q[0] * d.q[0] + d.q[1] * d.q[1] + d.q[2] * d.q[2] + d.q[3] * d.q[3]);
        if (std::fabs(n - 1) > 1e-3) {
          char b[64];
          std::snprintf(b, sizeof b, "%.6g", n);
          x.fail(r, std::string("rotation quaternion has norm ") + b + ", not 1");
        }
        for (double& c : d.q) c /= n;
      }
      if (pugi::xml_node t = pose.child("translation"))
        d.t = {x.number_or(t, "x", 0), x.number_or(t, "y", 0), x.number_or(t, "z", 0)};
    }
    // Limits normalise intensity to 0..1 and colour to 0..255; else the field's own range.
    if (d.role[INTENSITY] >= 0) {
      const Field& f = d.fields[d.role[INTENSITY]];
      if (pugi::xml_node l = s.child("intensityLimits")) {
        d.imin = x.number_or(l, "intensityMinimum", 0), d.imax = x.number_or(l, "intensityMaximum", 1);
        d.inorm = d.imax > d.imin;
      } else if (f.kind == Field::integer || f.kind == Field::scaled) {
        d.imin = f.lo(), d.imax = f.hi(), d.inorm = d.imax > d.imin;
      }
    }
    if (d.role[RED] >= 0 || d.role[GREEN] >= 0 || d.role[BLUE] >= 0) {
      static const char* lo[3] = {"colorRedMinimum", "colorGreenMinimum", "colorBlueMinimum"};
      static const char* hi[3] = {"colorRedMaximum", "colorGreenMaximum", "colorBlueMaximum"};
      pugi::xml_node l = s.child("colorLimits");
      d.cnorm = true;
      for (int c = 0; c < 3; ++c) {
        const int fi = d.role[RED + c];
        if (l) d.cmin[c] = x.number_or(l, lo[c], 0), d.cmax[c] = x.number_or(l, hi[c], 255);
        else if (fi >= 0 && d.fields[fi].kind != Field::f32 && d.fields[fi].kind != Field::f64)
          d.cmin[c] = d.fields[fi].lo(), d.cmax[c] = d.fields[fi].hi();
        if (!(d.cmax[c] > d.cmin[c])) d.cmin[c] = 0, d.cmax[c] = 255;
      }
    }
    out.push_back(std::move(d));
  }
  return out;
}

// ----- bytestreams -----

// Unpacks one field's bit stream; bytes of a value cut by a packet boundary wait in `stage_`.
class Unpacker {
 public:
  explicit Unpacker(const Field& f) : f_(f), mask_(f.bits >= 64 ? ~0ull : ((1ull << f.bits) - 1)) {}
  bool constant() const { return f_.bits == 0; }
  std::size_t ready() const { return vals_.size() - head_; }
  // The next n values (a constant field repeats its one value).
  const double* values(std::size_t n) {
    if (!constant()) return vals_.data() + head_;
    if (vals_.size() < n) vals_.assign(n, f_.lo());
    return vals_.data();
  }
  void consume(std::size_t n) {
    head_ += n;
    if (head_ == vals_.size()) vals_.clear(), head_ = 0;
    else if (head_ > (1u << 16) && head_ * 2 > vals_.size()) vals_.erase(vals_.begin(), vals_.begin() + head_), head_ = 0;
  }
  std::size_t staged() const { return stage_len_; }
  // Appends n bytes and decodes at most `limit` values (the records still wanted); bytes past
  // them stay staged (bounded by the caller), never decoded into a queue 64x their size.
  void feed(const std::uint8_t* p, std::size_t n, std::uint64_t limit) {
    if (constant() || n == 0) return;
    const std::uint64_t want = limit > ready() ? limit - ready() : 0;
    // Fast path: byte-aligned floats with nothing pending.
    if (stage_len_ == 0 && bit_ == 0 && (f_.kind == Field::f32 || f_.kind == Field::f64)) {
      const std::size_t w = f_.kind == Field::f32 ? 4 : 8, cnt = static_cast<std::size_t>(std::min<std::uint64_t>(n / w, want));
      const std::size_t at = vals_.size();
      vals_.resize(at + cnt);
      double* o = vals_.data() + at;
      if (w == 4)
        for (std::size_t i = 0; i < cnt; ++i) o[i] = get<float>(p + 4 * i);
      else
        std::memcpy(o, p, cnt * 8);
      append_stage(p + cnt * w, n - cnt * w);
      return;
    }
    append_stage(p, n);
    const std::uint64_t avail = static_cast<std::uint64_t>(stage_len_) * 8 - bit_;
    const std::size_t cnt = static_cast<std::size_t>(std::min<std::uint64_t>(avail / f_.bits, want));
    const std::size_t at = vals_.size();
    vals_.resize(at + cnt);
    double* o = vals_.data() + at;
    const std::uint8_t* s = stage_.data();
    std::uint64_t bit = bit_;
    const int b = f_.bits;
    for (std::size_t i = 0; i < cnt; ++i, bit += b) {
      std::uint64_t raw;
      const unsigned sh = bit & 7;
      if (b + sh <= 64) {
        raw = (get<std::uint64_t>(s + (bit >> 3)) >> sh) & mask_;
      } else {
        unsigned __int128 w;
        std::memcpy(&w, s + (bit >> 3), 16);
        raw = static_cast<std::uint64_t>(w >> sh) & mask_;
      }
      o[i] = convert(raw);
    }
    // Keep only the unconsumed bytes.
    const std::size_t used = static_cast<std::size_t>(bit >> 3);
    std::memmove(stage_.data(), stage_.data() + used, stage_len_ - used);
    stage_len_ -= used;
    bit_ = static_cast<unsigned>(bit & 7);
  }

 private:
  double convert(std::uint64_t raw) const {
    switch (f_.kind) {
      case Field::f32: {
        float v;
        std::uint32_t r32 = static_cast<std::uint32_t>(raw);
        std::memcpy(&v, &r32, 4);
        return v;
      }
      case Field::f64: {
        double v;
        std::memcpy(&v, &raw, 8);
        return v;
      }
      case Field::integer: return static_cast<double>(static_cast<std::int64_t>(raw + static_cast<std::uint64_t>(f_.min)));
      case Field::scaled:
        return static_cast<double>(static_cast<std::int64_t>(raw + static_cast<std::uint64_t>(f_.min))) * f_.scale + f_.offset;
    }
    return 0;
  }
  void append_stage(const std::uint8_t* p, std::size_t n) {
    if (stage_.size() < stage_len_ + n + 16) stage_.resize(stage_len_ + n + 16);
    std::memcpy(stage_.data() + stage_len_, p, n);
    stage_len_ += n;
    std::memset(stage_.data() + stage_len_, 0, 16);  // the wide loads may read past the end
  }
  Field f_;
  std::uint64_t mask_;
  std::vector<std::uint8_t> stage_;
  std::size_t stage_len_ = 0;
  unsigned bit_ = 0;
  std::vector<double> vals_;
  std::size_t head_ = 0;
};

// Attribute values as float without overflowing (a file may hold any double).
float to_float(double v) {
  return std::isnan(v) ? static_cast<float>(v) : static_cast<float>(std::clamp(v, -3.0e38, 3.0e38));
}

void read_points(Pager& pg, const ScanDesc& d, const ReadOptions& opt, Scan& s) {
  const std::string where = "XML " + d.xml_path + "/points";
  const std::uint64_t phys = d.file_offset;
  if (phys % kPage >= kLogical || phys + kSectionHeader > pg.size())
    pg.fail(phys, "compressed vector section offset " + std::to_string(phys) + " (from " + where + ") is outside the file's data");
  const std::uint64_t start = to_logical(phys);
  std::uint8_t h[kSectionHeader];
  pg.read(start, h, sizeof h);
  const std::uint64_t sec_len = get<std::uint64_t>(h + 8), data_phys = get<std::uint64_t>(h + 16);
  const std::uint64_t file_logical = pg.pages() * kLogical;
  if (h[0] != 1) pg.fail(phys, "not a compressed vector section (section id " + std::to_string(h[0]) + ", expected 1)");
  if (sec_len < kSectionHeader || sec_len > file_logical - start)
    pg.fail(phys, "compressed vector section length " + std::to_string(sec_len) + " does not fit in the file");
  const std::uint64_t end = start + sec_len;
  if (data_phys % kPage >= kLogical || (d.records > 0 && (to_logical(data_phys) < start + kSectionHeader || to_logical(data_phys) >= end)))
    pg.fail(phys, "compressed vector section: data offset " + std::to_string(data_phys) + " is outside the section");
  // Each record takes at least its fields' bits, so a count the section cannot hold is refused here.
  std::uint64_t bits = 0;
  for (auto& f : d.fields) bits += f.bits;
  if (bits > 0 && d.records > (sec_len - kSectionHeader) * 8 / bits)
    pg.fail(phys, where + " claims " + std::to_string(d.records) + " records of " + std::to_string(bits) + " bits, its section of " +
                      std::to_string(sec_len) + " bytes holds at most " + std::to_string((sec_len - kSectionHeader) * 8 / bits));
  if (opt.on_header) opt.on_header(d.records);
  if (d.records == 0 || opt.header_only) return;
  if (bits == 0) pg.fail(phys, where + ": every prototype field is a constant (0 bits); " + std::to_string(d.records) + " records would all be one point");

  PointCloud& cloud = s.cloud;
  const std::size_t base = cloud.size();
  const int nf = static_cast<int>(d.fields.size());
  std::vector<std::unique_ptr<Unpacker>> un(nf);
  auto need = [&](int role) {
    const int fi = d.role[role];
    if (fi >= 0 && !un[fi]) un[fi] = std::make_unique<Unpacker>(d.fields[fi]);
  };
  const int c0 = d.spherical ? RANGE : X;
  for (int r = c0; r < c0 + 3; ++r) need(r);
  for (int r = CART_INVALID; r < NROLES; ++r) need(r);
  // Attributes of this scan (none with xyz_only); the cloud may already hold earlier scans (their values stay).
  const bool keep = !opt.xyz_only;
  Attribute* inten = keep && d.role[INTENSITY] >= 0 ? &cloud.attribute("intensity") : nullptr;
  Attribute* rgb = keep && (d.role[RED] >= 0 || d.role[GREEN] >= 0 || d.role[BLUE] >= 0) ? &cloud.attribute("rgb", 3) : nullptr;
  Attribute* row = keep && d.role[ROW] >= 0 ? &cloud.attribute("row_index") : nullptr;
  Attribute* col = keep && d.role[COL] >= 0 ? &cloud.attribute("column_index") : nullptr;
  const int inv = d.spherical ? d.role[SPH_INVALID] : d.role[CART_INVALID];
  // After the attributes exist, so theirs are reserved too (no doubling growth); streamed,
  // a window at a time.
  if (!opt.on_points) cloud.reserve(base + static_cast<std::size_t>(std::min<std::uint64_t>(d.records, bits > 0 ? d.records : (1u << 20))));

  const bool pose = opt.e57_apply_pose && d.has_pose;
  const double w = d.q[0], qx = d.q[1], qy = d.q[2], qz = d.q[3];
  const double R[9] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * w), 2 * (qx * qz + qy * w),
                       2 * (qx * qy + qz * w), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * w),
                       2 * (qx * qz - qy * w), 2 * (qy * qz + qx * w), 1 - 2 * (qx * qx + qy * qy)};

  std::uint64_t done = 0;
  std::vector<std::uint8_t> pkt;
  std::vector<const double*> vp(nf, nullptr);
  // Scanner grids repeat each azimuth down a column and each elevation across columns:
  // a small direct-mapped memo saves most of the sin/cos work of spherical data.
  struct SinCos {
    double key, s, c;
  };
  std::vector<SinCos> memo(d.spherical ? 8192 : 0, SinCos{std::nan(""), 0, 0});
  auto sincos = [&](double v, double& sn, double& cs) {
    std::uint64_t b;
    std::memcpy(&b, &v, 8);
    SinCos& e = memo[((b ^ (b >> 31)) * 0x9E3779B97F4A7C15ull) >> 51];
    if (e.key != v) e = {v, std::sin(v), std::cos(v)};
    sn = e.s, cs = e.c;
  };
  auto emit = [&](std::size_t n) {
    for (int i = 0; i < nf; ++i)
      if (un[i]) vp[i] = un[i]->values(n);
    const double* A = vp[d.role[c0]];
    const double* B = vp[d.role[c0 + 1]];
    const double* C = vp[d.role[c0 + 2]];
    const double* I = inv >= 0 ? vp[inv] : nullptr;
    const std::size_t first = cloud.size();
    float* out = cloud.grow(n);
    std::size_t m = 0;
    const Vec3d* off = cloud.has_offset() ? &cloud.offset() : nullptr;
    for (std::size_t k = 0; k < n; ++k) {
      if (I && I[k] != 0) {
        ++s.dropped_invalid;
        continue;
      }
      double x = A[k], y = B[k], z = C[k];
      if (d.spherical) {
        double sa, ca, se, ce;
        sincos(y, sa, ca);
        sincos(z, se, ce);
        const double r = x;
        x = r * ce * ca, y = r * ce * sa, z = r * se;
      }
      if (pose) {
        const double px = x, py = y, pz = z;
        x = R[0] * px + R[1] * py + R[2] * pz + d.t[0];
        y = R[3] * px + R[4] * py + R[5] * pz + d.t[1];
        z = R[6] * px + R[7] * py + R[8] * pz + d.t[2];
      }
      // Beyond 10^12 m is no scan (and would overflow the float storage): counted with NaN/Inf.
      if (!(std::fabs(x) < 1e12 && std::fabs(y) < 1e12 && std::fabs(z) < 1e12)) {
        ++cloud.dropped_nonfinite;
        continue;
      }
      if (!off) cloud.ensure_offset(x, y, z), off = &cloud.offset();
      out[3 * m] = static_cast<float>(x - (*off)[0]);
      out[3 * m + 1] = static_cast<float>(y - (*off)[1]);
      out[3 * m + 2] = static_cast<float>(z - (*off)[2]);
      ++m;
      if (inten) {
        const double v = vp[d.role[INTENSITY]][k];
        inten->data.push_back(to_float(d.inorm ? (v - d.imin) / (d.imax - d.imin) : v));
      }
      if (rgb)
        for (int ch = 0; ch < 3; ++ch) {
          const int fi = d.role[RED + ch];
          const double v = fi >= 0 ? vp[fi][k] : d.cmin[ch];
          rgb->data.push_back(to_float((v - d.cmin[ch]) / (d.cmax[ch] - d.cmin[ch]) * 255.0));
        }
      if (row) row->data.push_back(to_float(vp[d.role[ROW]][k]));
      if (col) col->data.push_back(to_float(vp[d.role[COL]][k]));
    }
    cloud.truncate(first + m);
    for (auto& u : un)
      if (u && !u->constant()) u->consume(n);
    done += n;
    hand_on_points(cloud, opt);  // streamed: the scan is never held whole
  };
  auto ready = [&] {
    std::uint64_t n = d.records - done;
    for (auto& u : un)
      if (u && !u->constant()) n = std::min<std::uint64_t>(n, u->ready());
    return static_cast<std::size_t>(n);
  };

  std::uint64_t at = to_logical(data_phys);
  while (done < d.records) {
    if (at + 4 > end)
      pg.fail(to_physical(std::min(at, end)), where + ": the section ends after " + std::to_string(done) + " of " +
                                                  std::to_string(d.records) + " records");
    std::uint8_t ph[6] = {0};
    pg.read(at, ph, 4);
    const std::uint64_t len = static_cast<std::uint64_t>(get<std::uint16_t>(ph + 2)) + 1;
    if (at + len > end)
      pg.fail(to_physical(at), "packet of " + std::to_string(len) + " bytes runs past the end of its section (" + where + ")");
    if (ph[0] == 0 || ph[0] == 2) {  // index and empty packets
      at += len;
      continue;
    }
    if (ph[0] != 1) pg.fail(to_physical(at), "unknown packet type " + std::to_string(ph[0]) + " (" + where + ")");
    pkt.resize(len);
    pg.read(at, pkt.data(), len);
    if (len < 6) pg.fail(to_physical(at), "data packet of " + std::to_string(len) + " bytes is shorter than its header");
    const std::size_t nbs = get<std::uint16_t>(pkt.data() + 4);
    if (nbs != d.fields.size())
      pg.fail(to_physical(at), "data packet has " + std::to_string(nbs) + " bytestreams, the prototype at " + where + " has " +
                                   std::to_string(d.fields.size()) + " fields");
    std::size_t pos = 6 + 2 * nbs;
    if (pos > len) pg.fail(to_physical(at), "data packet's bytestream table is longer than the packet");
    std::uint64_t total = 0;
    for (std::size_t i = 0; i < nbs; ++i) total += get<std::uint16_t>(pkt.data() + 6 + 2 * i);
    if (pos + total > len)
      pg.fail(to_physical(at), "data packet's bytestreams (" + std::to_string(total) + " bytes) are longer than the packet (" +
                                   std::to_string(len - pos) + " bytes after its header)");
    for (std::size_t i = 0; i < nbs; ++i) {
      const std::size_t bl = get<std::uint16_t>(pkt.data() + 6 + 2 * i);
      if (un[i]) {
        un[i]->feed(pkt.data() + pos, bl, d.records - done);
        if (un[i]->staged() > (64u << 20))
          pg.fail(to_physical(at), "bytestream '" + d.fields[i].name + "' runs more than 64 MiB ahead of the others (" + where + ")");
      }
      pos += bl;
    }
    for (std::size_t n; (n = ready()) > 0;) emit(std::min<std::size_t>(n, 1u << 16));
    at += len;
  }
  // Fields appearing in this scan only: earlier scans' points get zeros (attribute() fills new ones).
  (void)base;
}

}  // namespace

std::vector<Scan> read_e57(std::FILE* f, const std::string& name, const ReadOptions& opt) {
  Pager pg(f, name);
  pg.on_read = opt.on_bytes;
  if (pg.size() == 0) throw InputError(name + ": empty file");
  std::uint8_t raw[kPage];
  if (fseeko(f, 0, SEEK_SET) != 0) pg.fail(0, "cannot seek");
  const std::size_t got = std::fread(raw, 1, sizeof raw, f);
  if (got < 8 || std::memcmp(raw, "ASTM-E57", 8) != 0) pg.fail(0, "not an E57 file (no 'ASTM-E57' signature)");
  if (got < kHeaderSize) pg.fail(got, "truncated E57 header (" + std::to_string(got) + " of 48 bytes)");
  const std::uint32_t major = get<std::uint32_t>(raw + 8);
  const std::uint64_t phys_len = get<std::uint64_t>(raw + 16), xml_off = get<std::uint64_t>(raw + 24),
                      xml_len = get<std::uint64_t>(raw + 32), page = get<std::uint64_t>(raw + 40);
  if (major != 1) pg.fail(8, "unsupported E57 version " + std::to_string(major) + " (1 is read)");
  if (page != kPage) pg.fail(40, "page size " + std::to_string(page) + " (E57 1.0 files use 1024)");
  if (phys_len % kPage != 0) pg.fail(16, "file length " + std::to_string(phys_len) + " in the header is not a whole number of pages");
  if (phys_len > pg.size())
    pg.fail(pg.size(), "truncated: the header gives " + std::to_string(phys_len) + " bytes, the file has " + std::to_string(pg.size()));
  pg.set_pages(phys_len / kPage);
  if (xml_off % kPage >= kLogical || xml_off >= phys_len)
    pg.fail(24, "XML section offset " + std::to_string(xml_off) + " is outside the file's data");
  if (xml_len > (phys_len / kPage) * kLogical - to_logical(xml_off))
    pg.fail(32, "XML section length " + std::to_string(xml_len) + " runs past the end of the file");
  std::uint8_t first[kHeaderSize];
  pg.read(0, first, sizeof first);  // checks page 0's CRC

  std::string xml(static_cast<std::size_t>(xml_len), '\0');
  pg.read(to_logical(xml_off), xml.data(), xml.size());
  pugi::xml_document doc;
  const pugi::xml_parse_result pr = doc.load_buffer(xml.data(), xml.size(), pugi::parse_default, pugi::encoding_utf8);
  if (!pr)
    pg.fail(to_physical(to_logical(xml_off) + static_cast<std::uint64_t>(std::max<std::ptrdiff_t>(0, pr.offset))),
            std::string("XML section is not well formed: ") + pr.description());
  xml.clear();
  xml.shrink_to_fit();
  Xml x{name};
  pugi::xml_node root = doc.child("e57Root");
  if (!root) pg.fail(xml_off, "XML section has no e57Root element");
  std::vector<ScanDesc> scans = parse_scans(x, root);

  std::vector<const ScanDesc*> pick;
  if (opt.scan.empty()) {
    for (auto& d : scans) pick.push_back(&d);
  } else {
    for (auto& d : scans)
      if (d.guid == opt.scan || std::to_string(d.index) == opt.scan) pick.push_back(&d);
    if (pick.empty()) {
      std::string known;
      for (auto& d : scans) known += (known.empty() ? "" : ", ") + std::to_string(d.index) + " (" + d.guid + ")";
      throw InputError(name + ": no scan '" + opt.scan + "' in /data3D; scans: " + (known.empty() ? "none" : known));
    }
  }
  std::vector<Scan> out;
  std::optional<Vec3d> offset = opt.offset;
  for (const ScanDesc* d : pick) {
    Scan s;
    s.file = name;
    s.format = "e57";
    s.e57_index = d->index;
    s.e57_name = d->name;
    s.e57_guid = d->guid;
    for (auto& f : d->fields) s.e57_fields.push_back(f.name);
    if (offset) s.cloud.set_offset(*offset);
    if (opt.on_scan) opt.on_scan();
    read_points(pg, *d, opt, s);
    if (!offset && s.cloud.has_offset()) offset = s.cloud.offset();
    // The scanner sits at its frame's origin: known from a pose, or from spherical data.
    if (d->has_pose && opt.e57_apply_pose) s.cloud.origin = d->t;
    else if (d->spherical || d->has_pose) s.cloud.origin = Vec3d{0, 0, 0};
    s.e57_pose = d->has_pose;
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace roomtrace::io
