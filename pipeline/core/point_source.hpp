#pragma once
// Full-resolution points as a job holds them: replayed in order, a chunk at a time, never all
// in memory (a storey is hundreds of millions of points). Stages that need every point take
// a PointSource and make one streaming pass; a cloud in memory is one too (tests, tools).
#include <array>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"

namespace roomtrace {

struct PointChunk {
  std::size_t first = 0;       // index of xyz[0] in the whole sequence
  std::size_t n = 0;
  int scan = -1;               // every point of a chunk is from this scan; -1: not known
  const float* xyz = nullptr;  // 3 n floats, local frame (offset())
};

class PointSource {
 public:
  virtual ~PointSource() = default;
  virtual std::size_t size() const = 0;
  virtual const Vec3d& offset() const = 0;
  // Scan k holds points [scan_starts[k], scan_starts[k + 1]); empty: no scan is known.
  virtual const std::vector<std::size_t>& scan_starts() const = 0;
  // f(chunk) for every chunk, in order; chunks never span two scans.
  virtual void for_each(const std::function<void(const PointChunk&)>& f) const = 0;
  // Axis-aligned bounds, local frame (lo, hi); zeros when empty.
  virtual std::pair<std::array<float, 3>, std::array<float, 3>> bounds_local() const = 0;
  // Positions (3 floats each) of the points at the given indices (any order, repeats allowed), in one pass.
  virtual std::vector<float> fetch(const std::vector<std::size_t>& idx) const;
};

// A cloud in memory: chunks follow scan_starts or a scan_id attribute.
class CloudPoints : public PointSource {
 public:
  explicit CloudPoints(const PointCloud& c);
  std::size_t size() const override { return c_.size(); }
  const Vec3d& offset() const override { return c_.offset(); }
  const std::vector<std::size_t>& scan_starts() const override { return starts_; }
  void for_each(const std::function<void(const PointChunk&)>& f) const override;
  std::pair<std::array<float, 3>, std::array<float, 3>> bounds_local() const override;

 private:
  const PointCloud& c_;
  std::vector<std::size_t> starts_;
};

// A job's points, which ingest may level: a rotation set later is applied to every point as
// it is replayed (rotate_points), bounds included.
// The bounds of what src replays, by one pass (a rotated source's stored bounds are stale).
std::pair<std::array<float, 3>, std::array<float, 3>> bounds_by_pass(const PointSource& src);

class RotatablePoints : public PointSource {
 public:
  // model = R · input (rows of R), about the local origin, as ingest levels.
  virtual void set_rotation(const std::array<std::array<double, 3>, 3>& R) = 0;
};

// p = R · p for n points (3 floats each), in double: the one rotation every source applies.
inline void rotate_points(const std::array<std::array<double, 3>, 3>& R, float* xyz, std::size_t n) {
  for (std::size_t j = 0; j < n; ++j) {
    float* q = xyz + 3 * j;
    const double x = q[0], y = q[1], z = q[2];
    for (int r = 0; r < 3; ++r) q[r] = static_cast<float>(R[r][0] * x + R[r][1] * y + R[r][2] * z);
  }
}

// Points spilled to a file of float xyz while the inputs are read (each input parsed once,
// E57 and text being slow to parse), replayed from a read-only mapping (rotated: by buffered
// reads). The file is removed with the object.
class SpilledPoints : public RotatablePoints {
 public:
  SpilledPoints(const std::string& path, const Vec3d& offset);
  ~SpilledPoints() override;
  SpilledPoints(const SpilledPoints&) = delete;
  SpilledPoints& operator=(const SpilledPoints&) = delete;
  // Appends the next scan's points (local frame of offset()).
  void add_scan(const float* xyz, std::size_t n);
  // The same a window at a time: begin_scan(), then append() each window of that scan.
  void begin_scan() { starts_.push_back(n_); }
  void append(const float* xyz, std::size_t n);
  void finish();  // no more scans: the file is flushed and replayed from here on
  void set_rotation(const std::array<std::array<double, 3>, 3>& R) override;
  std::size_t size() const override { return n_; }
  const Vec3d& offset() const override { return offset_; }
  const std::vector<std::size_t>& scan_starts() const override { return starts_; }
  void for_each(const std::function<void(const PointChunk&)>& f) const override;
  std::pair<std::array<float, 3>, std::array<float, 3>> bounds_local() const override;
  // A sample (fewer points than one in 64) is read where it lies in the file, not by a pass.
  std::vector<float> fetch(const std::vector<std::size_t>& idx) const override;
  static constexpr std::size_t kChunk = 1 << 20;  // points per read

 private:
  std::string path_;
  Vec3d offset_;
  std::FILE* f_ = nullptr;
  std::size_t n_ = 0;
  std::vector<std::size_t> starts_;
  std::array<float, 3> lo_{}, hi_{};
  bool rotated_ = false;
  std::array<std::array<double, 3>, 3> R_{};
  mutable bool bounds_stale_ = false;
};

// n points (3 floats each) local to `from` written to out local to `to`, in float: how the
// spill and the replay put every scan on the first scan's offset (the same floats either way).
void rebase_points(const float* xyz, std::size_t n, const Vec3d& from, const Vec3d& to, float* out);

// Every point in the 27 cells (edge `cell`, lattice at the local origin) around each seed
// (3 floats each), in one pass: f(seed, point). A bit filter skips most points far from
// every seed cheaply. also, if given, sees every chunk of the pass (after its lookups).
void for_each_near(const PointSource& src, const std::vector<float>& seeds, double cell,
                   const std::function<void(std::uint32_t seed, const float* p)>& f,
                   const std::function<void(const PointChunk&)>& also = {});

}  // namespace roomtrace
