#include "pipeline/io/e57_writer.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <pugixml.hpp>
#include <sstream>
#include <stdexcept>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/io/e57_format.hpp"

namespace roomtrace::io {
using namespace e57;

void E57WriteOptions::check() const {
  if (!(range_step > 0 && range_step <= 1)) throw OptionError("e57.range_step: must be in (0, 1] m");
  if (!(angle_step > 0 && angle_step <= 0.01)) throw OptionError("e57.angle_step: must be in (0, 0.01] rad");
  if (intensity_bits < 1 || intensity_bits > 32) throw OptionError("e57.intensity_bits: must be 1..32");
}

namespace {

// The logical byte stream, cut into checksummed pages as it fills.
class PageWriter {
 public:
  explicit PageWriter(std::FILE* f) : f_(f) {}
  std::uint64_t pos() const { return pos_; }
  void write(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    while (n > 0) {
      const std::size_t at = pos_ % kLogical, take = std::min<std::size_t>(n, kLogical - at);
      std::memcpy(page_ + at, p, take);
      p += take, n -= take, pos_ += take;
      if (pos_ % kLogical == 0) flush();
    }
  }
  void pad4() {
    static const std::uint8_t z[4] = {0, 0, 0, 0};
    if (pos_ % 4) write(z, 4 - pos_ % 4);
  }
  // Ends the last page and rewrites page 0 with the header; returns the physical length.
  std::uint64_t finish(const std::uint8_t* header, std::size_t n) {
    if (pos_ % kLogical) {
      std::memset(page_ + pos_ % kLogical, 0, kLogical - pos_ % kLogical);
      pos_ += kLogical - pos_ % kLogical;
      flush();
    }
    std::memcpy(page0_, header, n);
    put_page(page0_, true);
    return pages_ * kPage;
  }
  std::uint64_t pages_after_finish() const { return pages_ + (pos_ % kLogical ? 1 : 0); }

 private:
  void flush() {
    if (pages_ == 0) std::memcpy(page0_, page_, kLogical);
    put_page(page_, false);
    ++pages_;
  }
  void put_page(const std::uint8_t* logical, bool first) {
    std::uint8_t out[kPage];
    std::memcpy(out, logical, kLogical);
    const std::uint32_t c = __builtin_bswap32(crc32c(out, kLogical));
    std::memcpy(out + kLogical, &c, 4);
    if (first && fseeko(f_, 0, SEEK_SET) != 0) throw std::runtime_error("cannot seek");
    if (std::fwrite(out, 1, kPage, f_) != kPage) throw std::runtime_error("short write");
  }
  std::FILE* f_;
  std::uint8_t page_[kLogical] = {}, page0_[kLogical] = {};
  std::uint64_t pos_ = 0, pages_ = 0;
};

struct OutField {
  std::string name;
  enum Kind { f32, f64, integer, scaled } kind;
  std::int64_t min = 0, max = 0;
  double scale = 1;
  int bits = 0;
  std::uint64_t encode(double v) const {
    switch (kind) {
      case f32: {
        const float x = static_cast<float>(v);
        std::uint32_t r;
        std::memcpy(&r, &x, 4);
        return r;
      }
      case f64: {
        std::uint64_t r;
        std::memcpy(&r, &v, 8);
        return r;
      }
      default: {
        const double q = kind == scaled ? std::round(v / scale) : std::round(v);
        const std::int64_t i = static_cast<std::int64_t>(std::clamp(q, static_cast<double>(min), static_cast<double>(max)));
        return static_cast<std::uint64_t>(i) - static_cast<std::uint64_t>(min);
      }
    }
  }
};

OutField scaled(const std::string& n, double lo, double hi, double step) {
  OutField f{n, OutField::scaled};
  f.scale = step;
  f.min = static_cast<std::int64_t>(std::floor(lo / step));
  f.max = static_cast<std::int64_t>(std::ceil(hi / step));
  f.bits = bits_for_range(f.min, f.max);
  return f;
}
OutField integer(const std::string& n, std::int64_t lo, std::int64_t hi) {
  OutField f{n, OutField::integer};
  f.min = lo, f.max = hi, f.bits = bits_for_range(lo, hi);
  return f;
}

std::string num(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

std::string guid_of(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull, g = 0x9e3779b97f4a7c15ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull, g = (g ^ c) * 0x100000001b3ull + 7;
  char b[64];
  std::snprintf(b, sizeof b, "{%08x-%04x-%04x-%04x-%012llx}", static_cast<unsigned>(h >> 32), static_cast<unsigned>(h >> 16) & 0xffff,
                static_cast<unsigned>(h) & 0xffff, static_cast<unsigned>(g >> 48), static_cast<unsigned long long>(g & 0xffffffffffffull));
  return b;
}

pugi::xml_node child(pugi::xml_node parent, const char* name, const char* type) {
  pugi::xml_node n = parent.append_child(name);
  n.append_attribute("type") = type;
  return n;
}
void leaf(pugi::xml_node parent, const char* name, const char* type, const std::string& text) {
  child(parent, name, type).text().set(text.c_str());
}

}  // namespace

void write_e57(const std::string& path, const std::vector<E57WriteScan>& scans, const E57WriteOptions& opt) {
  opt.check();
  struct Plan {
    std::vector<OutField> fields;
    std::uint64_t records = 0;
    int role_inten = -1, role_rgb = -1, role_row = -1, role_col = -1, role_inv = -1;
  };
  std::vector<Plan> plans(scans.size());
  const bool sph = opt.coords == E57WriteOptions::Coords::spherical;
  for (std::size_t k = 0; k < scans.size(); ++k) {
    const E57WriteScan& s = scans[k];
    if (!s.cloud) throw std::invalid_argument("write_e57: scan without a cloud");
    const PointCloud& c = *s.cloud;
    Plan& p = plans[k];
    const Attribute* row = c.find("row_index");
    const Attribute* col = c.find("column_index");
    const bool grid = sph && s.grid_rows > 0 && row && col;
    if (sph) {
      double rmax = 1;
      // Range bound from the bounding box corners seen from the scanner.
      auto [lo, hi] = c.bounds();
      const Vec3d t = s.pose ? s.translation : Vec3d{0, 0, 0};
      for (int i = 0; i < 8; ++i) {
        const double dx = ((i & 1) ? hi[0] : lo[0]) - t[0], dy = ((i & 2) ? hi[1] : lo[1]) - t[1], dz = ((i & 4) ? hi[2] : lo[2]) - t[2];
        rmax = std::max(rmax, std::sqrt(dx * dx + dy * dy + dz * dz));
      }
      p.fields.push_back(scaled("sphericalRange", 0, rmax * 1.01, opt.range_step));
      p.fields.push_back(scaled("sphericalAzimuth", -M_PI, M_PI, opt.angle_step));
      p.fields.push_back(scaled("sphericalElevation", -M_PI / 2, M_PI / 2, opt.angle_step));
      p.role_inv = static_cast<int>(p.fields.size());
      p.fields.push_back(integer("sphericalInvalidState", 0, 2));
    } else {
      const OutField::Kind kind = opt.coords == E57WriteOptions::Coords::cartesian_float ? OutField::f32 : OutField::f64;
      for (const char* n : {"cartesianX", "cartesianY", "cartesianZ"}) {
        OutField f{n, kind};
        f.bits = kind == OutField::f32 ? 32 : 64;
        p.fields.push_back(f);
      }
    }
    if (c.find("intensity")) {
      p.role_inten = static_cast<int>(p.fields.size());
      p.fields.push_back(scaled("intensity", 0, 1, 1.0 / ((1ull << opt.intensity_bits) - 1)));
    }
    if (const Attribute* a = c.find("rgb"); a && a->components == 3) {
      p.role_rgb = static_cast<int>(p.fields.size());
      for (const char* n : {"colorRed", "colorGreen", "colorBlue"}) p.fields.push_back(integer(n, 0, 255));
    }
    if (row && col) {
      float rmax = 0, cmax = 0;
      for (float v : row->data) rmax = std::max(rmax, v);
      for (float v : col->data) cmax = std::max(cmax, v);
      if (grid) rmax = std::max<float>(rmax, static_cast<float>(s.grid_rows - 1));
      p.role_row = static_cast<int>(p.fields.size());
      p.fields.push_back(integer("rowIndex", 0, static_cast<std::int64_t>(rmax)));
      p.role_col = static_cast<int>(p.fields.size());
      p.fields.push_back(integer("columnIndex", 0, static_cast<std::int64_t>(cmax)));
    }
    p.records = c.size();
    if (grid && c.size() > 0) {
      p.records = (static_cast<std::uint64_t>(col->data.back()) + 1) * s.grid_rows;
      for (std::size_t i = 0; i < c.size(); ++i)  // the fill needs cells in order, each once
        if (row->data[i] >= s.grid_rows ||
            (i > 0 && static_cast<std::uint64_t>(col->data[i]) * s.grid_rows + static_cast<std::uint64_t>(row->data[i]) <=
                          static_cast<std::uint64_t>(col->data[i - 1]) * s.grid_rows + static_cast<std::uint64_t>(row->data[i - 1])))
          throw std::invalid_argument("write_e57: row/column indices are not in grid order");
    }
  }

  write_file_atomic(path, [&](std::FILE* f) {
    PageWriter w(f);
    std::uint8_t zero[kHeaderSize] = {};
    w.write(zero, sizeof zero);  // the header, rewritten at the end
    std::vector<std::uint64_t> offsets(scans.size());
    for (std::size_t k = 0; k < scans.size(); ++k) {
      const E57WriteScan& s = scans[k];
      const Plan& p = plans[k];
      const PointCloud& c = *s.cloud;
      const int nf = static_cast<int>(p.fields.size());
      int bits = 0;
      for (auto& fl : p.fields) bits += fl.bits;
      // Records per packet: a multiple of 8, so every bytestream ends on a whole byte.
      const std::size_t room = kMaxPacket - 6 - 2 * nf - 4 * nf;
      std::uint64_t per = std::max<std::uint64_t>(8, (room * 8 / std::max(1, bits)) / 8 * 8);
      per = std::min<std::uint64_t>(per, 65536 / 8 * 8);
      const std::uint64_t packets = p.records == 0 ? 0 : (p.records + per - 1) / per;
      // The section length is known before writing: every packet's size follows from its count.
      auto packet_len = [&](std::uint64_t n) {
        std::uint64_t len = 6 + 2 * nf;
        for (auto& fl : p.fields) len += (n * fl.bits + 7) / 8;
        return (len + 3) / 4 * 4;
      };
      w.pad4();
      const std::uint64_t start = w.pos();
      std::uint64_t sec_len = kSectionHeader;
      for (std::uint64_t q = 0; q < packets; ++q) sec_len += packet_len(std::min(per, p.records - q * per));
      std::uint8_t hdr[kSectionHeader] = {};
      hdr[0] = 1;
      const std::uint64_t data_phys = to_physical(start + kSectionHeader), zero64 = 0;
      std::memcpy(hdr + 8, &sec_len, 8);
      std::memcpy(hdr + 16, &data_phys, 8);
      std::memcpy(hdr + 24, &zero64, 8);
      w.write(hdr, sizeof hdr);
      offsets[k] = to_physical(start);

      // Pose inverse: scan = R^T (file - t).
      const std::array<double, 4> q = s.pose ? s.quat_wxyz : std::array<double, 4>{1, 0, 0, 0};
      const Vec3d t = s.pose ? s.translation : Vec3d{0, 0, 0};
      const double qw = q[0], qx = q[1], qy = q[2], qz = q[3];
      const double R[9] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
                           2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
                           2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)};
      const Attribute* inten = c.find("intensity");
      const Attribute* rgb = p.role_rgb >= 0 ? c.find("rgb") : nullptr;
      const Attribute* row = p.role_row >= 0 ? c.find("row_index") : nullptr;
      const Attribute* col = p.role_col >= 0 ? c.find("column_index") : nullptr;
      const bool grid = sph && s.grid_rows > 0 && row && col;
      std::size_t i = 0;       // next point
      std::uint64_t cell = 0;  // next grid cell
      std::vector<double> v(nf);
      auto next = [&](std::uint64_t* raw) {
        std::fill(v.begin(), v.end(), 0.0);
        bool have = true;
        if (grid) {
          const std::uint64_t pc = i >= c.size() ? ~0ull : static_cast<std::uint64_t>(col->data[i]) * s.grid_rows + static_cast<std::uint64_t>(row->data[i]);
          have = pc == cell;
          if (!have) {  // a ray that came back with nothing
            v[p.role_inv] = 2;
            v[p.role_row] = static_cast<double>(cell % s.grid_rows), v[p.role_col] = static_cast<double>(cell / s.grid_rows);
          }
          ++cell;
        }
        if (have) {
          const Vec3d wp = c.world(i);
          const double dx = wp[0] - t[0], dy = wp[1] - t[1], dz = wp[2] - t[2];
          const double lx = R[0] * dx + R[3] * dy + R[6] * dz, ly = R[1] * dx + R[4] * dy + R[7] * dz, lz = R[2] * dx + R[5] * dy + R[8] * dz;
          if (sph) {
            const double r = std::sqrt(lx * lx + ly * ly + lz * lz);
            v[0] = r, v[1] = std::atan2(ly, lx), v[2] = r > 0 ? std::asin(std::clamp(lz / r, -1.0, 1.0)) : 0;
          } else {
            v[0] = lx, v[1] = ly, v[2] = lz;
          }
          if (inten) v[p.role_inten] = std::clamp(inten->data[i], 0.f, 1.f);
          if (rgb)
            for (int ch = 0; ch < 3; ++ch) v[p.role_rgb + ch] = rgb->data[3 * i + ch];
          if (row) v[p.role_row] = row->data[i], v[p.role_col] = col->data[i];
          ++i;
        }
        for (int fi = 0; fi < nf; ++fi) raw[fi] = p.fields[fi].encode(v[fi]);
      };

      std::vector<std::vector<std::uint8_t>> streams(nf);
      std::vector<std::uint64_t> raw(nf);
      std::vector<std::uint8_t> pkt;
      for (std::uint64_t q = 0; q < packets; ++q) {
        const std::uint64_t n = std::min(per, p.records - q * per);
        for (int fi = 0; fi < nf; ++fi) streams[fi].assign((n * p.fields[fi].bits + 7) / 8 + 16, 0);
        for (std::uint64_t r = 0; r < n; ++r) {
          next(raw.data());
          for (int fi = 0; fi < nf; ++fi) {
            const int b = p.fields[fi].bits;
            if (b == 0) continue;
            const std::uint64_t bit = r * b;
            std::uint8_t* d = streams[fi].data() + bit / 8;
            unsigned __int128 word;
            std::memcpy(&word, d, 16);
            word |= static_cast<unsigned __int128>(raw[fi]) << (bit % 8);
            std::memcpy(d, &word, 16);
          }
        }
        const std::uint64_t len = packet_len(n);
        pkt.assign(len, 0);
        pkt[0] = 1;
        const std::uint16_t lm1 = static_cast<std::uint16_t>(len - 1), cnt = static_cast<std::uint16_t>(nf);
        std::memcpy(&pkt[2], &lm1, 2);
        std::memcpy(&pkt[4], &cnt, 2);
        std::size_t at = 6 + 2 * nf;
        for (int fi = 0; fi < nf; ++fi) {
          const std::uint16_t bl = static_cast<std::uint16_t>((n * p.fields[fi].bits + 7) / 8);
          std::memcpy(&pkt[6 + 2 * fi], &bl, 2);
          std::memcpy(&pkt[at], streams[fi].data(), bl);
          at += bl;
        }
        w.write(pkt.data(), pkt.size());
      }
    }

    // The XML section.
    pugi::xml_document doc;
    pugi::xml_node root = child(doc, "e57Root", "Structure");
    root.append_attribute("xmlns") = kNamespace;
    leaf(root, "formatName", "String", "ASTM E57 3D Imaging Data File");
    std::string all_guids;
    for (auto& s : scans) all_guids += s.guid + s.name;
    leaf(root, "guid", "String", guid_of("file" + all_guids));
    leaf(root, "versionMajor", "Integer", "1");
    leaf(root, "versionMinor", "Integer", "0");
    leaf(root, "e57LibraryVersion", "String", "roomtrace");
    leaf(root, "coordinateMetadata", "String", "");
    pugi::xml_node d3 = child(root, "data3D", "Vector");
    d3.append_attribute("allowHeterogeneousChildren") = "1";
    for (std::size_t k = 0; k < scans.size(); ++k) {
      const E57WriteScan& s = scans[k];
      const Plan& p = plans[k];
      pugi::xml_node sc = child(d3, "vectorChild", "Structure");
      // Derived from the content, so the same scans give the same file (and other scans another guid).
      std::string seed = s.name + "#" + std::to_string(k) + "#" + std::to_string(s.cloud->size());
      if (!s.cloud->empty())
        for (const Vec3d& p : {s.cloud->world(0), s.cloud->world(s.cloud->size() - 1)}) seed += num(p[0]) + num(p[1]) + num(p[2]);
      leaf(sc, "guid", "String", s.guid.empty() ? guid_of(seed) : s.guid);
      leaf(sc, "name", "String", s.name);
      if (s.pose) {
        pugi::xml_node pose = child(sc, "pose", "Structure");
        pugi::xml_node rot = child(pose, "rotation", "Structure");
        const char* qn[4] = {"w", "x", "y", "z"};
        for (int c = 0; c < 4; ++c) leaf(rot, qn[c], "Float", num(s.quat_wxyz[c]));
        pugi::xml_node tr = child(pose, "translation", "Structure");
        for (int c = 0; c < 3; ++c) leaf(tr, qn[c + 1], "Float", num(s.translation[c]));
      }
      if (p.role_inten >= 0) {
        pugi::xml_node l = child(sc, "intensityLimits", "Structure");
        leaf(l, "intensityMinimum", "Float", "0");
        leaf(l, "intensityMaximum", "Float", "1");
      }
      if (p.role_rgb >= 0) {
        pugi::xml_node l = child(sc, "colorLimits", "Structure");
        for (const char* n : {"colorRedMinimum", "colorGreenMinimum", "colorBlueMinimum"}) leaf(l, n, "Integer", "0");
        for (const char* n : {"colorRedMaximum", "colorGreenMaximum", "colorBlueMaximum"}) leaf(l, n, "Integer", "255");
      }
      pugi::xml_node pts = child(sc, "points", "CompressedVector");
      pts.append_attribute("fileOffset") = std::to_string(offsets[k]).c_str();
      pts.append_attribute("recordCount") = std::to_string(p.records).c_str();
      pugi::xml_node proto = child(pts, "prototype", "Structure");
      for (auto& fl : p.fields) {
        pugi::xml_node n = proto.append_child(fl.name.c_str());
        if (fl.kind == OutField::f32 || fl.kind == OutField::f64) {
          n.append_attribute("type") = "Float";
          n.append_attribute("precision") = fl.kind == OutField::f32 ? "single" : "double";
        } else {
          n.append_attribute("type") = fl.kind == OutField::scaled ? "ScaledInteger" : "Integer";
          n.append_attribute("minimum") = std::to_string(fl.min).c_str();
          n.append_attribute("maximum") = std::to_string(fl.max).c_str();
          if (fl.kind == OutField::scaled) n.append_attribute("scale") = num(fl.scale).c_str();
        }
      }
      child(pts, "codecs", "Vector").append_attribute("allowHeterogeneousChildren") = "1";
    }
    child(root, "images2D", "Vector").append_attribute("allowHeterogeneousChildren") = "1";
    std::ostringstream xs;
    doc.save(xs, " ", pugi::format_default, pugi::encoding_utf8);
    const std::string xml = xs.str();
    w.pad4();
    const std::uint64_t xml_phys = to_physical(w.pos());
    w.write(xml.data(), xml.size());

    std::uint8_t head[kHeaderSize] = {};
    std::memcpy(head, "ASTM-E57", 8);
    const std::uint32_t major = 1, minor = 0;
    const std::uint64_t plen = w.pages_after_finish() * kPage, xlen = xml.size(), page = kPage;
    std::memcpy(head + 8, &major, 4);
    std::memcpy(head + 12, &minor, 4);
    std::memcpy(head + 16, &plen, 8);
    std::memcpy(head + 24, &xml_phys, 8);
    std::memcpy(head + 32, &xlen, 8);
    std::memcpy(head + 40, &page, 8);
    w.finish(head, sizeof head);
  });
}

}  // namespace roomtrace::io
