#include "pipeline/io/ply_writer.hpp"

#include <fcntl.h>

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <thread>
#include <vector>

#include "pipeline/core/atomic_file.hpp"

namespace roomtrace::io {
namespace {
using Kind = PlyColumn::Type;
struct Col {
  const Attribute* a;
  int comp;
  std::string name;
  Kind kind;
};
// The PLY header's type name, with its trailing space.
const char* type_name(Kind t) { return t == Kind::u8 ? "uchar " : t == Kind::u16 ? "ushort " : t == Kind::i32 ? "int " : "float "; }
bool is_int_attr(const std::string& n) {
  return n == "label" || n == "instance" || n == "scan_id" || n == "surface" || n == "source" || n == "plane";
}
}  // namespace

void write_ply(const std::string& path, const PointCloud& c, const PlyWriteOptions& opt) {
  const auto& o = c.offset();
  const bool dbl = opt.double_xyz || std::fabs(o[0]) > 1e4 || std::fabs(o[1]) > 1e4 || std::fabs(o[2]) > 1e4;
  std::vector<Col> cols;
  for (const auto& a : c.attributes()) {
    if (a.name == "rgb" && a.components == 3) {
      for (int k = 0; k < 3; ++k) cols.push_back({&a, k, k == 0 ? "red" : k == 1 ? "green" : "blue", Kind::u8});
    } else if (a.name == "normal" && a.components == 3) {
      for (int k = 0; k < 3; ++k) cols.push_back({&a, k, std::string("n") + "xyz"[k], Kind::f32});
    } else {
      for (int k = 0; k < a.components; ++k)
        cols.push_back({&a, k, a.components == 1 ? a.name : a.name + "_" + std::to_string(k),
                        is_int_attr(a.name) ? Kind::i32 : Kind::f32});
    }
  }
  write_file_atomic(path, [&](std::FILE* f) {
    std::string h = "ply\nformat ";
    h += opt.binary ? "binary_little_endian 1.0\n" : "ascii 1.0\n";
    h += "comment written by roomtrace\nelement vertex " + std::to_string(c.size()) + "\n";
    const char* xt = dbl ? "double" : "float";
    for (const char* ax : {"x", "y", "z"}) h += std::string("property ") + xt + " " + ax + "\n";
    for (auto& col : cols)
      h += std::string("property ") + type_name(col.kind) + col.name + "\n";
    h += "end_header\n";
    std::fwrite(h.data(), 1, h.size(), f);
    std::vector<char> buf;
    buf.reserve(1 << 20);
    auto flush = [&] {
      if (std::fwrite(buf.data(), 1, buf.size(), f) != buf.size()) throw std::runtime_error("short write");
      buf.clear();
    };
    auto put = [&](const void* p, std::size_t n) {
      const char* cp = static_cast<const char*>(p);
      buf.insert(buf.end(), cp, cp + n);
    };
    char line[64];
    for (std::size_t i = 0; i < c.size(); ++i) {
      Vec3d w = c.world(i);
      if (opt.binary) {
        if (dbl) put(w.data(), 24);
        else {
          float p[3] = {static_cast<float>(w[0]), static_cast<float>(w[1]), static_cast<float>(w[2])};
          put(p, 12);
        }
      } else {
        int n = std::snprintf(line, sizeof line, dbl ? "%.9g %.9g %.9g" : "%.7g %.7g %.7g", w[0], w[1], w[2]);
        put(line, n);
      }
      for (auto& col : cols) {
        float v = col.a->data[i * col.a->components + col.comp];
        if (opt.binary) {
          if (col.kind == Kind::u8) { std::uint8_t u = static_cast<std::uint8_t>(std::lround(std::fmin(255.f, std::fmax(0.f, v)))); put(&u, 1); }
          else if (col.kind == Kind::i32) { std::int32_t u = static_cast<std::int32_t>(std::lround(v)); put(&u, 4); }
          else put(&v, 4);
        } else {
          int n = col.kind == Kind::f32 ? std::snprintf(line, sizeof line, " %.7g", v)
                                        : std::snprintf(line, sizeof line, " %ld", std::lround(v));
          put(line, n);
        }
      }
      if (!opt.binary) buf.push_back('\n');
      if (buf.size() > (1u << 20) - 256) flush();
    }
    flush();
  });
}

namespace {
class StreamSink final : public PlyPointSink {
 public:
  StreamSink(std::FILE* f, bool dbl, std::vector<PlyColumn> cols) : f_(f), dbl_(dbl), cols_(std::move(cols)), rec_(dbl ? 24 : 12) {
    for (auto& c : cols_) rec_ += type_bytes(c.type);
    for (auto& b : buf_) b.resize(kBuf);
  }
  ~StreamSink() override {
    if (writer_.joinable()) writer_.join();
  }
  void add(const Vec3d& w, const float* v) override {
    encode(w, v, buf_[cur_].data() + pos_);
    ++n_;
    if ((pos_ += rec_) > kBuf - rec_) flush_async();
  }
  std::size_t record_bytes() const override { return rec_; }
  bool float_xyz() const override { return !dbl_; }
  void add_records(const char* r, std::size_t n) override {
    while (n) {
      const std::size_t room = (kBuf - pos_) / rec_, k = std::min(n, room);
      std::memcpy(buf_[cur_].data() + pos_, r, k * rec_);
      r += k * rec_, n -= k, n_ += k;
      if ((pos_ += k * rec_) > kBuf - rec_) flush_async();
    }
  }
  void encode(const Vec3d& w, const float* v, char* o) const override {
    if (dbl_) {
      std::memcpy(o, w.data(), 24), o += 24;
    } else {
      const float p[3] = {static_cast<float>(w[0]), static_cast<float>(w[1]), static_cast<float>(w[2])};
      std::memcpy(o, p, 12), o += 12;
    }
    for (std::size_t k = 0; k < cols_.size(); ++k) {
      const PlyColumn::Type t = cols_[k].type;
      if (t == PlyColumn::f32) {
        std::memcpy(o, &v[k], 4), o += 4;
        continue;
      }
      // lround without its libm call for the usual small values (labels, surface ids): in
      // double, x + 0.5 is exact and truncates to the same integer.
      const double x = v[k];
      const long u = std::fabs(x) < 2147483648.0 ? (x >= 0 ? static_cast<long>(x + 0.5) : -static_cast<long>(0.5 - x)) : std::lround(v[k]);
      const long hi = t == PlyColumn::u8 ? 255 : t == PlyColumn::u16 ? 65535 : 2147483647L;
      if (u < (t == PlyColumn::i32 ? -2147483647L - 1 : 0) || u > hi)
        throw std::logic_error("PLY column " + cols_[k].name + ": " + std::to_string(u) + " does not fit its type");
      if (t == PlyColumn::u8) *o++ = static_cast<char>(static_cast<std::uint8_t>(u));
      else if (t == PlyColumn::u16) {
        const std::uint16_t s = static_cast<std::uint16_t>(u);
        std::memcpy(o, &s, 2), o += 2;
      } else {
        const std::int32_t s = static_cast<std::int32_t>(u);
        std::memcpy(o, &s, 4), o += 4;
      }
    }
  }
  static std::size_t type_bytes(PlyColumn::Type t) { return t == PlyColumn::u8 ? 1 : t == PlyColumn::u16 ? 2 : 4; }
  // Everything handed over is written (and a write error thrown) when this returns.
  void flush() {
    flush_async();
    wait();
  }
  std::size_t count() const { return n_; }

 private:
  static constexpr std::size_t kBuf = 4u << 20;
  // The full buffer goes to the disk on a thread of its own while the other one fills: the
  // kernel's copy of 16–24 bytes a point overlaps the work that makes the points.
  void flush_async() {
    wait();
    if (!pos_) return;
    const std::size_t n = pos_;
    const char* data = buf_[cur_].data();
    writer_ = std::thread([this, data, n] {
      ok_ = std::fwrite(data, 1, n, f_) == n && std::fflush(f_) == 0;
      // The disk starts on what is written now, not all at once at the file's fsync (the
      // reconstructed cloud of a large job is hundreds of MB: seconds of fsync at the end).
      if (ok_) ::sync_file_range(fileno(f_), 0, 0, SYNC_FILE_RANGE_WRITE);
    });
    cur_ ^= 1, pos_ = 0;
  }
  void wait() {
    if (writer_.joinable()) writer_.join();
    if (!ok_) throw std::runtime_error("short write");
  }
  std::FILE* f_;
  bool dbl_;
  std::vector<PlyColumn> cols_;
  std::size_t rec_;
  std::vector<char> buf_[2];
  int cur_ = 0;
  std::size_t pos_ = 0;
  std::thread writer_;
  bool ok_ = true;
  std::size_t n_ = 0;
};

// "element vertex N" and a comment padded so that the two lines always take kSlot bytes.
constexpr std::size_t kSlot = 64;
std::string count_slot(std::size_t n) {
  std::string a = "element vertex " + std::to_string(n) + "\n", b = "comment";
  const std::size_t used = a.size() + b.size() + 1;
  b.append(kSlot - used, ' ');
  return a + b + "\n";
}
}  // namespace

std::size_t write_ply_streamed(const std::string& path, const Vec3d& o, const std::vector<PlyColumn>& columns,
                               const std::function<void(PlyPointSink&)>& produce) {
  const bool dbl = std::fabs(o[0]) > 1e4 || std::fabs(o[1]) > 1e4 || std::fabs(o[2]) > 1e4;
  std::size_t n = 0;
  write_file_atomic(path, [&](std::FILE* f) {
    std::string h = "ply\nformat binary_little_endian 1.0\ncomment written by roomtrace\n";
    const long slot = static_cast<long>(h.size());
    h += count_slot(0);
    const char* xt = dbl ? "double" : "float";
    for (const char* ax : {"x", "y", "z"}) h += std::string("property ") + xt + " " + ax + "\n";
    for (auto& c : columns) h += std::string("property ") + type_name(c.type) + c.name + "\n";
    h += "end_header\n";
    if (std::fwrite(h.data(), 1, h.size(), f) != h.size()) throw std::runtime_error("short write");
    StreamSink sink(f, dbl, columns);
    produce(sink);
    sink.flush();
    n = sink.count();
    const std::string s = count_slot(n);
    if (std::fseek(f, slot, SEEK_SET) != 0 || std::fwrite(s.data(), 1, s.size(), f) != s.size() || std::fseek(f, 0, SEEK_END) != 0)
      throw std::runtime_error("cannot patch the vertex count");
  });
  return n;
}

}  // namespace roomtrace::io
