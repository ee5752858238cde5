// PLY reader: ascii, binary_little_endian, binary_big_endian; any property order and type.
#include <bit>
#include <cmath>
#include <cstring>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace {

enum class T : std::uint8_t { i8, u8, i16, u16, i32, u32, f32, f64 };
int type_size(T t) {
  static const int s[] = {1, 1, 2, 2, 4, 4, 4, 8};
  return s[static_cast<int>(t)];
}
bool parse_type(std::string_view s, T& t) {
  static const std::pair<const char*, T> names[] = {
      {"char", T::i8},   {"int8", T::i8},    {"uchar", T::u8},   {"uint8", T::u8},
      {"short", T::i16}, {"int16", T::i16},  {"ushort", T::u16}, {"uint16", T::u16},
      {"int", T::i32},   {"int32", T::i32},  {"uint", T::u32},   {"uint32", T::u32},
      {"float", T::f32}, {"float32", T::f32}, {"double", T::f64}, {"float64", T::f64}};
  for (auto& [n, v] : names)
    if (s == n) { t = v; return true; }
  return false;
}

template <class V>
V load(const char* p, bool swap) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  if (swap) {
    if constexpr (sizeof(V) == 2) { auto u = std::bit_cast<std::uint16_t>(v); u = __builtin_bswap16(u); v = std::bit_cast<V>(u); }
    if constexpr (sizeof(V) == 4) { auto u = std::bit_cast<std::uint32_t>(v); u = __builtin_bswap32(u); v = std::bit_cast<V>(u); }
    if constexpr (sizeof(V) == 8) { auto u = std::bit_cast<std::uint64_t>(v); u = __builtin_bswap64(u); v = std::bit_cast<V>(u); }
  }
  return v;
}

inline double decode(const char* p, T t, bool swap) {
  switch (t) {
    case T::i8: return static_cast<std::int8_t>(*p);
    case T::u8: return static_cast<std::uint8_t>(*p);
    case T::i16: return load<std::int16_t>(p, swap);
    case T::u16: return load<std::uint16_t>(p, swap);
    case T::i32: return load<std::int32_t>(p, swap);
    case T::u32: return load<std::uint32_t>(p, swap);
    case T::f32: return load<float>(p, swap);
    case T::f64: return load<double>(p, swap);
  }
  return 0;
}

struct Prop {
  std::string name;
  T type = T::f32;
  bool list = false;
  T count_type = T::u8;
};
struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Prop> props;
  bool has_list() const {
    for (auto& p : props) if (p.list) return true;
    return false;
  }
  std::size_t stride() const {
    std::size_t s = 0;
    for (auto& p : props) s += type_size(p.type);
    return s;
  }
};

enum class Fmt { ascii, le, be };

// Where each vertex property goes: axis 0-2, or attribute index + component, or nowhere.
struct Target {
  int axis = -1;
  int attr = -1;
  int comp = 0;
};

class PlyReader {
 public:
  PlyReader(std::FILE* f, const std::string& name, const ReadOptions& opt) : r_(f, name), opt_(opt) { r_.on_read = opt.on_bytes; }

  PointCloud run() {
    header();
    for (auto& e : elements_) {
      if (e.name == "vertex") {
        check_fits(e);
        if (opt_.on_header) opt_.on_header(e.count);
        if (opt_.header_only) return std::move(cloud_);
        vertices(e);
        return std::move(cloud_);
      }
      skip_element(e);
    }
    r_.fail("no 'element vertex' in the header");
  }

 private:
  void header() {
    std::string_view line;
    if (!r_.getline(line, opt_.max_line)) throw InputError(r_.name() + ": empty file");
    if (line != "ply") r_.fail("not a PLY file (first line is " + shown(line) + ", expected 'ply')");
    std::vector<std::string_view> tok;
    bool have_format = false;
    for (;;) {
      if (!r_.getline(line, opt_.max_line)) r_.fail("header ends before 'end_header'");
      split_ws(line, tok);
      if (tok.empty()) continue;
      const auto& k = tok[0];
      if (k == "comment" || k == "obj_info") continue;
      if (k == "end_header") break;
      if (k == "format") {
        if (tok.size() < 2) r_.fail("format line without a format");
        if (tok[1] == "ascii") fmt_ = Fmt::ascii;
        else if (tok[1] == "binary_little_endian") fmt_ = Fmt::le;
        else if (tok[1] == "binary_big_endian") fmt_ = Fmt::be;
        else r_.fail("unknown PLY format " + shown(tok[1]));
        have_format = true;
      } else if (k == "element") {
        Element e;
        if (tok.size() != 3 || !parse_u64(tok[2], e.count)) r_.fail("bad element line " + shown(line));
        e.name = std::string(tok[1]);
        elements_.push_back(std::move(e));
      } else if (k == "property") {
        if (elements_.empty()) r_.fail("property before any element");
        Prop p;
        if (tok.size() == 5 && tok[1] == "list") {
          p.list = true;
          if (!parse_type(tok[2], p.count_type)) r_.fail("unknown property type " + shown(tok[2]));
          if (!parse_type(tok[3], p.type)) r_.fail("unknown property type " + shown(tok[3]));
          p.name = std::string(tok[4]);
        } else if (tok.size() == 3) {
          if (!parse_type(tok[1], p.type)) r_.fail("unknown property type " + shown(tok[1]));
          p.name = std::string(tok[2]);
        } else {
          r_.fail("bad property line " + shown(line));
        }
        elements_.back().props.push_back(std::move(p));
      } else {
        r_.fail("unknown header keyword " + shown(k));
      }
    }
    if (!have_format) r_.fail("header has no format line");
  }

  // Refuses up front a header that promises more vertices than the rest of the file holds:
  // binary records have a fixed size; an ASCII vertex takes at least "0 " per property.
  void check_fits(const Element& e) {
    const auto left = r_.bytes_left();
    if (!left || e.has_list()) return;
    const std::uint64_t per = fmt_ == Fmt::ascii ? 2 * e.props.size() : e.stride();
    const std::uint64_t room = *left + (fmt_ == Fmt::ascii ? 1 : 0);  // the last line may lack its newline
    if (per == 0 || e.count <= room / per) return;
    r_.fail_at_byte("truncated: header promises " + std::to_string(e.count) + " vertices (" + (fmt_ == Fmt::ascii ? "at least " : "") +
                    std::to_string(e.count * per) + " bytes) but only " + std::to_string(*left) + " bytes follow the header");
  }

  void skip_element(const Element& e) {
    if (fmt_ == Fmt::ascii) {
      std::string_view line;
      for (std::uint64_t i = 0; i < e.count; ++i)
        if (!r_.getline(line, opt_.max_line)) r_.fail("file ends inside element '" + e.name + "'");
      return;
    }
    std::vector<double> dummy;
    for (std::uint64_t i = 0; i < e.count; ++i) binary_record(e, dummy);
  }

  // Reads one binary record of an element with list properties; scalar values into vals.
  void binary_record(const Element& e, std::vector<double>& vals) {
    const bool swap = (fmt_ == Fmt::be) == (std::endian::native == std::endian::little);
    vals.clear();
    for (auto& p : e.props) {
      if (p.list) {
        need(type_size(p.count_type), e);
        double c = decode(r_.data(), p.count_type, swap);
        r_.consume(type_size(p.count_type));
        if (!(c >= 0) || c > 1e6) r_.fail_at_byte("bad list length in element '" + e.name + "'");
        std::size_t bytes = static_cast<std::size_t>(c) * type_size(p.type);
        need(bytes, e);
        r_.consume(bytes);
        vals.push_back(0);
      } else {
        need(type_size(p.type), e);
        vals.push_back(decode(r_.data(), p.type, swap));
        r_.consume(type_size(p.type));
      }
    }
  }

  void need(std::size_t n, const Element& e) {
    if (r_.fill(n) < n)
      r_.fail_at_byte("truncated: file ends inside element '" + e.name + "' (header promises " +
                      std::to_string(e.count) + ", " + std::to_string(got_) + " read)");
  }

  std::vector<Target> targets(const Element& e) {
    std::vector<Target> t(e.props.size());
    bool seen[3] = {false, false, false};
    for (std::size_t i = 0; i < e.props.size(); ++i) {
      if (e.props[i].list) continue;
      AttrSlot s = canonical_attribute(e.props[i].name);
      if (s.axis >= 0) {
        t[i].axis = s.axis;
        seen[s.axis] = true;
        continue;
      }
      if (opt_.xyz_only) continue;
      Attribute& a = cloud_.attribute(s.name, s.components);
      t[i].attr = cloud_.index_of(a.name);
      t[i].comp = s.component;
    }
    if (!seen[0] || !seen[1] || !seen[2]) r_.fail("vertex element lacks x, y or z");
    return t;
  }

  void vertices(const Element& e) {
    if (opt_.offset) cloud_.set_offset(*opt_.offset);
    const std::vector<Target> tg = targets(e);
    const std::size_t np = e.props.size();
    std::vector<double> vals(np);
    std::vector<float*> dst;  // attribute bases refreshed after growth
    auto push = [&](const double* v) {
      double p[3] = {0, 0, 0};
      for (std::size_t i = 0; i < np; ++i)
        if (tg[i].axis >= 0) p[tg[i].axis] = v[i];
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
        ++cloud_.dropped_nonfinite;
        return;
      }
      cloud_.add_world(p[0], p[1], p[2]);
      auto& attrs = cloud_.attributes_mut();
      for (auto& a : attrs) a.data.resize(a.data.size() + a.components, 0.f);
      for (std::size_t i = 0; i < np; ++i)
        if (tg[i].attr >= 0) {
          Attribute& a = attrs[tg[i].attr];
          a.data[a.data.size() - a.components + tg[i].comp] = static_cast<float>(v[i]);
        }
    };

    check_fits(e);
    const std::size_t min_bytes = fmt_ == Fmt::ascii ? 2 * np : std::max<std::size_t>(1, e.stride());
    if (!opt_.on_points) cloud_.reserve(r_.reserve_hint(e.count, min_bytes));

    if (fmt_ == Fmt::ascii) {
      std::string_view line;
      std::vector<std::string_view> tok;
      for (got_ = 0; got_ < e.count; ++got_) {
        if (!r_.getline(line, opt_.max_line))
          r_.fail("truncated: header promises " + std::to_string(e.count) + " vertices, file has " +
                  std::to_string(got_));
        split_ws(line, tok);
        std::size_t k = 0;
        for (std::size_t i = 0; i < np; ++i) {
          if (k >= tok.size()) r_.fail("vertex " + std::to_string(got_) + " has too few values");
          if (e.props[i].list) {
            std::uint64_t c;
            if (!parse_u64(tok[k], c) || c > tok.size()) r_.fail("bad list length " + shown(tok[k]));
            k += 1 + c;
            vals[i] = 0;
            continue;
          }
          if (!parse_double(tok[k], vals[i])) r_.fail("not a number: " + shown(tok[k]));
          ++k;
        }
        push(vals.data());
      }
      return;
    }

    const bool swap = (fmt_ == Fmt::be) == (std::endian::native == std::endian::little);
    if (e.has_list()) {
      for (got_ = 0; got_ < e.count; ++got_) {
        binary_record(e, vals);
        push(vals.data());
        if ((got_ & 0xffff) == 0xffff) hand_on_points(cloud_, opt_);  // streamed: windows of 65,536 points
      }
      hand_on_points(cloud_, opt_);
      return;
    }
    // Hot path: fixed-size records decoded straight into the arrays, no per-point dispatch
    // over unused properties.
    const std::size_t stride = e.stride();
    std::size_t axis_off[3] = {0, 0, 0};
    T axis_type[3] = {T::f32, T::f32, T::f32};
    struct AttrCol { std::size_t off; T type; int attr; int comp; };
    std::vector<AttrCol> acols;
    for (std::size_t i = 0, o = 0; i < np; o += type_size(e.props[i].type), ++i) {
      if (tg[i].axis >= 0) axis_off[tg[i].axis] = o, axis_type[tg[i].axis] = e.props[i].type;
      else if (tg[i].attr >= 0) acols.push_back({o, e.props[i].type, tg[i].attr, tg[i].comp});
    }
    const bool plain_f32 = !swap && axis_type[0] == T::f32 && axis_type[1] == T::f32 && axis_type[2] == T::f32;
    auto& attrs = cloud_.attributes_mut();
    const std::size_t batch = std::max<std::size_t>(1, (1u << 20) / std::max<std::size_t>(1, stride));
    got_ = 0;
    while (got_ < e.count) {
      std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(batch, e.count - got_));
      std::size_t have = r_.fill(want * stride) / stride;
      if (have == 0) need(stride, e);
      have = std::min(have, want);
      const char* base = r_.data();
      const std::size_t before = cloud_.size();
      float* dst = cloud_.grow(have);
      std::size_t kept = 0;
      if (plain_f32 && acols.empty() && cloud_.has_offset()) {
        // The common scan (float xyz, positions only): no branch per point, a non-finite
        // point is written and then overwritten by the next; the same sums as the loop below
        // at 2.4x its speed (`large`'s four passes decode 115 M points).
        const double o[3] = {cloud_.offset()[0], cloud_.offset()[1], cloud_.offset()[2]};
        for (std::size_t k = 0; k < have; ++k) {
          const char* rec = base + k * stride;
          std::uint32_t u[3];
          for (int a = 0; a < 3; ++a) std::memcpy(&u[a], rec + axis_off[a], 4);
          float* q = dst + 3 * kept;
          for (int a = 0; a < 3; ++a) q[a] = static_cast<float>(static_cast<double>(std::bit_cast<float>(u[a])) - o[a]);
          const bool finite = (u[0] & 0x7f800000u) != 0x7f800000u && (u[1] & 0x7f800000u) != 0x7f800000u && (u[2] & 0x7f800000u) != 0x7f800000u;
          kept += finite;
        }
        cloud_.dropped_nonfinite += have - kept;
      } else {
        for (std::size_t k = 0; k < have; ++k) {
          const char* rec = base + k * stride;
          double p[3];
          if (plain_f32) {
            float f[3];
            for (int a = 0; a < 3; ++a) std::memcpy(&f[a], rec + axis_off[a], 4);
            p[0] = f[0], p[1] = f[1], p[2] = f[2];
          } else {
            for (int a = 0; a < 3; ++a) p[a] = decode(rec + axis_off[a], axis_type[a], swap);
          }
          if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
            ++cloud_.dropped_nonfinite;
            continue;
          }
          cloud_.ensure_offset(p[0], p[1], p[2]);
          const Vec3d& o = cloud_.offset();
          float* q = dst + 3 * kept++;
          q[0] = static_cast<float>(p[0] - o[0]), q[1] = static_cast<float>(p[1] - o[1]), q[2] = static_cast<float>(p[2] - o[2]);
          if (acols.empty()) continue;
          for (auto& a : attrs) a.data.resize(a.data.size() + a.components, 0.f);
          for (const auto& c : acols) {
            Attribute& a = attrs[c.attr];
            a.data[a.data.size() - a.components + c.comp] = static_cast<float>(decode(rec + c.off, c.type, swap));
          }
        }
      }
      cloud_.truncate(before + kept);
      r_.consume(have * stride);
      got_ += have;
      hand_on_points(cloud_, opt_);
    }
  }

  ByteReader r_;
  const ReadOptions& opt_;
  Fmt fmt_ = Fmt::ascii;
  std::vector<Element> elements_;
  PointCloud cloud_;
  std::uint64_t got_ = 0;
};

}  // namespace

PointCloud read_ply(std::FILE* f, const std::string& name, const ReadOptions& opt) {
  return PlyReader(f, name, opt).run();
}

}  // namespace roomtrace::io
