#include "pipeline/ingest/ingest.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "pipeline/core/error.hpp"
#include "pipeline/core/sysinfo.hpp"

namespace roomtrace {
using Eigen::Matrix3d;
using Eigen::Vector3d;

void IngestOptions::check() const {
  auto bad = [](const std::string& f, double v, const std::string& rule) {
    std::ostringstream s;
    s << "ingest." << f << " = " << v << ": " << rule;
    throw OptionError(s.str());
  };
  if (samples < 100) bad("samples", samples, "must be at least 100");
  if (!(level_min_deg >= 0 && level_min_deg < 45)) bad("level_min_deg", level_min_deg, "must be in [0, 45)");
  if (!(min_extent >= 0)) bad("min_extent", min_extent, "must be non-negative");
  if (!(min_height >= 0)) bad("min_height", min_height, "must be non-negative");
  if (!(max_extent > min_extent)) bad("max_extent", max_extent, "must exceed min_extent");
  if (!(max_spacing > 0)) bad("max_spacing", max_spacing, "must be positive");
}

namespace {

std::string fmt(double v, int prec = 3) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v;
  return s.str();
}

std::uint64_t cell_key(const float* p, double inv) {
  auto c = [&](int k) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(p[k] * inv)) + (1 << 20)) & 0x1fffff; };
  return (c(0) << 42) | (c(1) << 21) | c(2);
}

// Every point within `cell` of a seed: f(seed, point, squared distance), in one pass.
template <class F>
void around_seeds(const PointSource& src, const std::vector<float>& seeds, double cell, F&& f, const std::function<void(const PointChunk&)>& also = {}) {
  for_each_near(src, seeds, cell, [&](std::uint32_t s, const float* r) {
    const float* p = &seeds[3 * s];
    const double d2 = (double(r[0]) - p[0]) * (r[0] - p[0]) + (double(r[1]) - p[1]) * (r[1] - p[1]) + (double(r[2]) - p[2]) * (r[2] - p[2]);
    if (d2 <= cell * cell) f(s, r, d2);
  }, also);
}

// Median of the seeds' nearest-neighbour distances (squared in `best`, 1e300: none found).
double median_nn(const std::vector<double>& best, int& found) {
  std::vector<double> d;
  found = 0;
  for (double b : best) {
    if (b < 1e300) ++found;
    d.push_back(b < 1e300 ? std::sqrt(b) : std::numeric_limits<double>::infinity());
  }
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

// Median nearest-neighbour distance of the seeds (duplicates under 0.1 mm ignored); +inf
// where none lies within `cell`.
double nn_spacing(const PointSource& src, const std::vector<float>& seeds, double cell, int& found) {
  std::vector<double> best(seeds.size() / 3, 1e300);
  around_seeds(src, seeds, cell, [&](std::uint32_t s, const float*, double d2) {
    if (d2 > 1e-8 && d2 < best[s]) best[s] = d2;
  });
  return median_nn(best, found);
}

void rotate(const Matrix3d& R, float* p) {
  const Vector3d q = R * Vector3d(p[0], p[1], p[2]);
  p[0] = static_cast<float>(q.x()), p[1] = static_cast<float>(q.y()), p[2] = static_cast<float>(q.z());
}

struct Sample {
  Vector3d p, n;  // local frame
  bool planar = false;
};

double angle_deg(const Vector3d& a, const Vector3d& b) { return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 / M_PI; }

// Rotation taking unit a to unit b (the shortest one; a half turn about x when opposite).
Matrix3d rotation_between(const Vector3d& a, const Vector3d& b) {
  const Vector3d v = a.cross(b);
  const double c = a.dot(b);
  if (c < -1 + 1e-12) return Eigen::AngleAxisd(M_PI, Vector3d::UnitX()).toRotationMatrix();
  Matrix3d vx;
  vx << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return Matrix3d::Identity() + vx + vx * vx / (1 + c);
}

struct Pair {
  Vector3d d;
  double lo = 0, hi = 0, score = 0;
  int n_lo = 0, n_hi = 0, perp = 0;
  bool single = false;  // one extended plane (a floor) only, at lo
};

// The floor/ceiling pair along direction d: the lowest and highest height bands (10 cm)
// that hold an extended plane's share of the samples facing along d, 1.8-6 m apart with the
// viewpoint between them; walls are the samples facing across d.
std::optional<Pair> pair_along(const Vector3d& d, const std::vector<Sample>& s, int planar, const Vector3d& view, bool single_ok) {
  const double ca = std::cos(10 * M_PI / 180), sa = std::sin(10 * M_PI / 180);
  std::map<long, int> bins;
  Pair p;
  p.d = d;
  for (auto& x : s) {
    if (!x.planar) continue;
    const double c = std::fabs(x.n.dot(d));
    if (c >= ca) ++bins[static_cast<long>(std::floor(x.p.dot(d) / 0.1))];
    else if (c <= sa) ++p.perp;
  }
  const int need = std::max(8, planar / 40);
  auto band = [&](long b) {
    int n = 0;
    for (long k = b - 1; k <= b + 1; ++k) {
      auto it = bins.find(k);
      if (it != bins.end()) n += it->second;
    }
    return n;
  };
  std::optional<long> lo, hi;
  for (auto& [b, n] : bins)
    if (band(b) >= need) {
      if (!lo) lo = b;
      hi = b;
    }
  if (!lo) return std::nullopt;
  const double v = view.dot(d);
  if (*hi - *lo < 18 || *hi - *lo > 60) {
    if (!single_ok) return std::nullopt;
    // One extended plane at an end, the viewpoint at least 0.5 m from it: a floor under a
    // camera that did not see the ceiling. The end with more samples.
    const long b = band(*lo) >= band(*hi) ? *lo : *hi;
    p.lo = p.hi = (b + 0.5) * 0.1;
    if (std::fabs(v - p.lo) < 0.5) return std::nullopt;
    p.single = true, p.n_lo = band(b);
    p.score = p.n_lo + 0.25 * p.perp;
    return p;
  }
  p.lo = (*lo + 0.5) * 0.1, p.hi = (*hi + 0.5) * 0.1;
  if (v < p.lo + 0.2 || v > p.hi - 0.2) return std::nullopt;
  p.n_lo = band(*lo), p.n_hi = band(*hi);
  if (std::min(p.n_lo, p.n_hi) * 8 < std::max(p.n_lo, p.n_hi)) return std::nullopt;  // a floor with a shelf's top, no pair
  p.score = p.n_lo + p.n_hi + 0.25 * p.perp;
  return p;
}

}  // namespace

std::vector<std::size_t> ingest_sample(std::size_t n, const IngestOptions& opt) {
  // 20000 for the extent, then the candidate seeds (drawn whether taken or not, as the seed
  // loop draws them).
  std::vector<std::size_t> drawn;
  if (n == 0) return drawn;
  std::mt19937_64 g(opt.random_seed + 7);
  std::uniform_int_distribution<std::size_t> u(0, n - 1);
  for (int i = 0; i < 20000; ++i) drawn.push_back(u(g));
  std::mt19937_64 rng(opt.random_seed);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  for (int i = 0; i < 12 * opt.samples; ++i) drawn.push_back(pick(rng));
  return drawn;
}

IngestResult ingest_points(const PointSource& cloud, std::vector<std::optional<Vec3d>>& origins, const std::string& name,
                           const IngestOptions& opt, const std::function<void(const PointChunk&)>& also) {
  opt.check();
  const double t0 = now_seconds();
  IngestResult r;
  CloudMeasures& m = r.measures;
  m.points = cloud.size();
  if (cloud.size() < 100) throw InputError(name + ": only " + std::to_string(cloud.size()) + " points: too few to hold a room");
  const std::vector<std::size_t> drawn = ingest_sample(cloud.size(), opt);
  std::vector<float> at = cloud.fetch(drawn);

  // Extent of the bulk (1-99 % of a sample): far outliers seen through windows do not count.
  auto robust_extent = [&](std::array<double, 3>& ext) {
    std::array<std::vector<float>, 3> v;
    for (int i = 0; i < 20000; ++i)
      for (int k = 0; k < 3; ++k) v[k].push_back(at[3 * i + k]);
    for (int k = 0; k < 3; ++k) {
      std::sort(v[k].begin(), v[k].end());
      ext[k] = v[k][v[k].size() * 99 / 100] - v[k][v[k].size() / 100];
    }
  };
  std::array<double, 3> ext{};
  robust_extent(ext);
  const std::string ext_text = fmt(ext[0], 2) + " × " + fmt(ext[1], 2) + " × " + fmt(ext[2], 2) + " m";
  if (std::max({ext[0], ext[1], ext[2]}) > opt.max_extent)
    throw InputError(name + ": the points span " + ext_text + " (1-99 % of them), larger than any storey (" + fmt(opt.max_extent, 0) +
                     " m): the coordinates are probably not metres (millimetres or centimetres read as metres?); set \"units\" "
                     "(\"mm\" or \"cm\") in a scans.json manifest");

  // Spacing: nearest neighbours of random seeds, within 5 cm, else 40 cm.
  // Seeds spread by area, not by density (a laser samples the floor under it hundreds of
  // times denser than a far wall): random points, one per 15 cm voxel.
  std::vector<float> seeds;  // 3 per seed
  {
    std::unordered_set<std::uint64_t> taken;
    for (int i = 0; i < 12 * opt.samples && static_cast<int>(seeds.size() / 3) < opt.samples; ++i) {
      const float* p = &at[3 * (20000 + i)];
      if (taken.insert(cell_key(p, 1 / 0.15)).second) seeds.insert(seeds.end(), p, p + 3);
    }
  }
  // The neighbourhoods below (noise and normals) reach 3.5 spacings, at least 10 cm: a dense
  // scan's are 10 cm, and one pass over the points within 10 cm of the seeds gives both the
  // spacing (its points within 5 cm) and their sums. A sparser cloud makes the passes apart.
  constexpr double kLeastNeighbourhood = 0.10;
  const std::size_t ns = seeds.size() / 3;
  std::vector<Vector3d> sum(ns, Vector3d::Zero());
  std::vector<Matrix3d> sq(ns, Matrix3d::Zero());
  std::vector<int> cnt(ns, 0);
  auto add_near = [&](std::uint32_t s, const float* q) {
    const Vector3d v(q[0], q[1], q[2]);
    sum[s] += v, sq[s] += v * v.transpose(), ++cnt[s];
  };
  int found = 0;
  double spacing;
  {
    std::vector<double> best(ns, 1e300);
    around_seeds(cloud, seeds, kLeastNeighbourhood, [&](std::uint32_t s, const float* q, double d2) {
      if (d2 <= 0.05 * 0.05 && d2 > 1e-8 && d2 < best[s]) best[s] = d2;  // nn_spacing(cloud, seeds, 0.05)
      add_near(s, q);
    }, also);
    spacing = median_nn(best, found);
  }
  if (!(spacing < 0.03)) spacing = nn_spacing(cloud, seeds, 0.4, found);
  m.spacing = std::isfinite(spacing) ? spacing : 0.4;
  if (!(spacing <= opt.max_spacing))
    throw InputError(name + ": too sparse to hold a room: measured point spacing " + (std::isfinite(spacing) ? fmt(spacing, 3) + " m" : "over 0.4 m") +
                     " (walls need at most " + fmt(opt.max_spacing, 2) + " m), " + std::to_string(cloud.size()) + " points over " + ext_text);

  // Noise and normals: plane fits over neighbourhoods of about 12 points' reach.
  m.neighbourhood = std::clamp(3.5 * m.spacing, kLeastNeighbourhood, 0.4);
  std::vector<Sample> samples;
  std::vector<double> rms;
  {
    if (m.neighbourhood != kLeastNeighbourhood) {  // wider than the first pass reached
      std::fill(sum.begin(), sum.end(), Vector3d::Zero());
      std::fill(sq.begin(), sq.end(), Matrix3d::Zero());
      std::fill(cnt.begin(), cnt.end(), 0);
      around_seeds(cloud, seeds, m.neighbourhood, [&](std::uint32_t s, const float* q, double) { add_near(s, q); });
    }
    for (std::size_t s = 0; s < ns; ++s) {
      const int n = cnt[s];
      if (n < 8) continue;
      const Vector3d mean = sum[s] / n;
      const Matrix3d cov = sq[s] / n - mean * mean.transpose();
      Eigen::SelfAdjointEigenSolver<Matrix3d> es(cov);
      const Vector3d l = es.eigenvalues().cwiseMax(0);
      if (l[1] < 0.1 * l[2]) continue;  // a line (an edge, a pipe, a scan line), no surface
      const float* p = &seeds[3 * s];
      Sample x{Vector3d(p[0], p[1], p[2]), es.eigenvectors().col(0), l[0] < 0.2 * l[1]};
      samples.push_back(x);
      rms.push_back(std::sqrt(l[0]));
    }
  }
  m.samples = static_cast<int>(rms.size());
  if (!rms.empty()) {
    std::nth_element(rms.begin(), rms.begin() + rms.size() / 2, rms.end());
    m.noise = rms[rms.size() / 2];
  }

  // Up: dominant normal directions of the planar samples, then the best floor/ceiling pair.
  FrameEstimate& f = r.frame;
  int planar = 0;
  for (auto& x : samples) planar += x.planar;
  Vector3d view = Vector3d::Zero();
  {
    int nv = 0;
    const Vec3d& off = cloud.offset();
    for (auto& o : origins)
      if (o) view += Vector3d((*o)[0] - off[0], (*o)[1] - off[1], (*o)[2] - off[2]), ++nv;
    if (nv) view /= nv;
    else {
      for (auto& x : samples) view += x.p;
      if (!samples.empty()) view /= static_cast<double>(samples.size());
    }
  }
  std::vector<Vector3d> dirs;
  {
    const double c8 = std::cos(8 * M_PI / 180), c20 = std::cos(20 * M_PI / 180);
    std::vector<char> used(samples.size(), 0);
    for (int round = 0; round < 5; ++round) {
      int best = -1, best_n = 0;
      for (std::size_t i = 0; i < samples.size(); i += std::max<std::size_t>(1, samples.size() / 400)) {
        if (!samples[i].planar || used[i]) continue;
        int n = 0;
        for (std::size_t j = 0; j < samples.size(); ++j)
          if (samples[j].planar && !used[j] && std::fabs(samples[j].n.dot(samples[i].n)) >= c8) ++n;
        if (n > best_n) best_n = n, best = static_cast<int>(i);
      }
      if (best < 0 || best_n < std::max(10, planar / 20)) break;
      Vector3d acc = Vector3d::Zero();
      const Vector3d b = samples[best].n;
      for (std::size_t j = 0; j < samples.size(); ++j)
        if (samples[j].planar && !used[j] && std::fabs(samples[j].n.dot(b)) >= c8) acc += samples[j].n.dot(b) > 0 ? samples[j].n : -samples[j].n;
      const Vector3d d = acc.normalized();
      dirs.push_back(d);
      for (std::size_t j = 0; j < samples.size(); ++j)
        if (samples[j].planar && std::fabs(samples[j].n.dot(d)) >= c20) used[j] = 1;
    }
  }
  // Inputs are z-up far more often than not, and camera frames have y along gravity: the
  // input's z stays up unless another pair is clearly larger (twice its score).
  std::optional<Pair> best, along_z, along_y;
  for (const Vector3d& d0 : dirs) {
    // A camera frame (y along gravity) may hold its floor alone.
    auto p = pair_along(d0, samples, planar, view, std::fabs(d0.y()) > std::cos(10 * M_PI / 180));
    if (!p) continue;
    if (std::fabs(d0.z()) > std::cos(10 * M_PI / 180)) {
      if (!along_z || p->score > along_z->score) along_z = p;
      continue;
    }
    if (std::fabs(d0.y()) > std::cos(10 * M_PI / 180)) {
      if (!along_y || p->score > along_y->score) along_y = p;
      continue;
    }
    if (!best || p->score > best->score) best = p;
  }
  // y (camera frames) before another axis unless that one's pair is clearly larger.
  if (along_y && (!best || best->score < 2 * along_y->score)) best = along_y;
  if (along_z && (!best || best->score < 2 * along_z->score)) best = along_z;
  Vector3d up = Vector3d::UnitZ();
  if (best) {
    f.found = true;
    Vector3d d = best->d;
    f.separation = best->hi - best->lo;
    if (best->single) {
      // The floor's side is where the plane is; up points from it to the viewpoint.
      const double v = view.dot(d);
      if (v < best->lo) d = -d;
    }
    if (best->single) {
      up = d, f.how = "the one extended plane (floor) below the viewpoint, no ceiling seen";
    } else if (std::fabs(d.z()) > std::cos(10 * M_PI / 180)) {
      up = d.z() > 0 ? d : -d;
      f.how = "the input's +z side";
    } else {
      // Furniture tops (tables, seats, cabinets) stand on the floor: more horizontal faces
      // in the lower 1.3 m than under the ceiling.
      int near_lo = 0, near_hi = 0;
      const double ca = std::cos(10 * M_PI / 180);
      for (auto& x : samples) {
        if (!x.planar || std::fabs(x.n.dot(d)) < ca) continue;
        const double h = x.p.dot(d);
        if (h > best->lo + 0.3 && h < best->lo + 1.3) ++near_lo;
        if (h < best->hi - 0.3 && h > best->hi - 1.3) ++near_hi;
      }
      if (near_lo >= 10 && near_lo > 1.5 * near_hi) up = d, f.how = "furniture tops nearer one side (" + std::to_string(near_lo) + " vs " + std::to_string(near_hi) + " samples)";
      else if (near_hi >= 10 && near_hi > 1.5 * near_lo) up = -d, f.how = "furniture tops nearer one side (" + std::to_string(near_hi) + " vs " + std::to_string(near_lo) + " samples)";
      else if (std::fabs(d.y()) > std::cos(10 * M_PI / 180)) up = d.y() < 0 ? d : -d, f.how = "the camera convention (y down)";
      else {
        const int ax = std::fabs(d.x()) >= std::fabs(d.y()) ? 0 : 1;
        up = d[ax] > 0 ? d : -d, f.how = std::string("the input's +") + "xy"[ax] + " side";
      }
    }
  }
  // Not z-up (a camera frame): the horizontal samples alone can be degrees off (a strip of
  // floor seen at a grazing angle, desk tops), so up is refined to be the direction most
  // along the horizontal normals and most across the vertical ones, by least squares with
  // both sets weighted equally. z-up inputs keep their z.
  if (best && std::fabs(up.z()) < std::cos(10 * M_PI / 180)) {
    const double c10 = std::cos(10 * M_PI / 180), s10 = std::sin(10 * M_PI / 180);
    for (int it = 0; it < 3; ++it) {
      Matrix3d mh = Matrix3d::Zero(), mv = Matrix3d::Zero();
      int nh = 0, nv = 0;
      for (auto& x : samples) {
        if (!x.planar) continue;
        const double c = std::fabs(x.n.dot(up));
        if (c >= c10) mh += x.n * x.n.transpose(), ++nh;
        else if (c <= s10) mv += x.n * x.n.transpose(), ++nv;
      }
      if (nh < 20 || nv < 20) break;
      Eigen::SelfAdjointEigenSolver<Matrix3d> es(mv / nv - mh / nh);
      Vector3d u = es.eigenvectors().col(0);
      if (u.dot(up) < 0) u = -u;
      if (angle_deg(u, up) > 8) break;
      f.refined_deg += angle_deg(u, up);
      up = u;
    }
  }
  f.up = {up.x(), up.y(), up.z()};
  f.tilt_deg = angle_deg(up, Vector3d::UnitZ());
  if (!best)
    r.warnings.push_back(name + ": no floor/ceiling pair found (parallel planes 1.8-6 m apart around the viewpoint): z taken as up");
  if (best && opt.level && f.tilt_deg >= opt.level_min_deg) {
    const Matrix3d R = rotation_between(up, Vector3d::UnitZ());
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) f.rotation[i][j] = R(i, j);
    f.leveled = true;
    for (int i = 0; i < 20000; ++i) rotate(R, &at[3 * i]);  // the extent's sample, leveled
    const Vec3d& off = cloud.offset();
    for (auto& o : origins)
      if (o) {
        const Vector3d q = R * Vector3d((*o)[0] - off[0], (*o)[1] - off[1], (*o)[2] - off[2]);
        o = Vec3d{off[0] + q.x(), off[1] + q.y(), off[2] + q.z()};
      }
    r.warnings.push_back(name + ": not z-up: up found along (" + fmt(up.x()) + ", " + fmt(up.y()) + ", " + fmt(up.z()) + ") of the input, " +
                         fmt(f.tilt_deg, 1) + "° from +z (floor and ceiling " + fmt(f.separation, 2) + " m apart; sign from " + f.how +
                         "); the cloud was leveled and every output is in the leveled frame (model.json \"frame\")");
  }
  if (f.leveled) robust_extent(ext);
  m.extent = ext;
  const std::string ext2 = fmt(ext[0], 2) + " × " + fmt(ext[1], 2) + " × " + fmt(ext[2], 2) + " m";
  if (std::max(ext[0], ext[1]) < opt.min_extent || ext[2] < opt.min_height)
    throw InputError(name + ": too small to hold a room: the points span " + ext2 + " (1-99 % of them; a room needs " + fmt(opt.min_extent, 1) +
                     " m across and " + fmt(opt.min_height, 1) + " m high), measured point spacing " + fmt(m.spacing, 3) + " m");
  r.seconds = now_seconds() - t0;
  return r;
}

IngestResult ingest_cloud(PointCloud& cloud, std::vector<std::optional<Vec3d>>& origins, const std::string& name, const IngestOptions& opt) {
  IngestResult r = ingest_points(CloudPoints(cloud), origins, name, opt);
  if (!r.frame.leveled) return r;
  Matrix3d R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = r.frame.rotation[i][j];
  for (std::size_t i = 0; i < cloud.size(); ++i) rotate(R, cloud.local_mut(i));
  if (Attribute* n = cloud.find("normal"); n && n->components == 3)
    for (std::size_t i = 0; i + 2 < n->data.size(); i += 3) rotate(R, &n->data[i]);
  if (cloud.origin) {
    const Vec3d& off = cloud.offset();
    const Vector3d q = R * Vector3d((*cloud.origin)[0] - off[0], (*cloud.origin)[1] - off[1], (*cloud.origin)[2] - off[2]);
    cloud.origin = Vec3d{off[0] + q.x(), off[1] + q.y(), off[2] + q.z()};
  }
  return r;
}

}  // namespace roomtrace
