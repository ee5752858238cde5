#include "pipeline/planes/plane_common.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <iterator>
#include <mutex>
#include <sstream>
#include <thread>

#include "pipeline/core/error.hpp"
#include "pipeline/core/parallel.hpp"
#include "pipeline/geometry2d/hull2d.hpp"

namespace roomtrace {

namespace {
[[noreturn]] void bad(const std::string& field, double v, const std::string& rule) {
  std::ostringstream s;
  s << field << " = " << v << ": " << rule;
  throw OptionError(s.str());
}
}  // namespace

void PlaneFitOptions::check(const std::string& o) const {
  if (!(distance_tolerance > 0 && distance_tolerance < 1)) bad(o + ".fit.distance_tolerance", distance_tolerance, "must be within (0, 1) m");
  if (min_inliers < 3) bad(o + ".fit.min_inliers", min_inliers, "must be at least 3");
  if (!(min_area >= 0)) bad(o + ".fit.min_area", min_area, "must be >= 0 m²");
  if (!(max_rms > 0)) bad(o + ".fit.max_rms", max_rms, "must be positive");
  if (!(patch_cell > 0.001 && patch_cell < 10)) bad(o + ".fit.patch_cell", patch_cell, "must be within (0.001, 10) m");
  if (!(outline_alpha >= 0)) bad(o + ".fit.outline_alpha", outline_alpha, "must be >= 0 (0 = automatic)");
  if (max_planes < 1 || max_planes > 10000) bad(o + ".fit.max_planes", max_planes, "must be within [1, 10000]");
}

void RhtOptions::check() const {
  fit.check("RhtOptions");
  if (!(min_point_distance >= 0)) bad("RhtOptions.min_point_distance", min_point_distance, "must be >= 0 m");
  if (!(max_point_distance > min_point_distance)) bad("RhtOptions.max_point_distance", max_point_distance, "must exceed min_point_distance");
  if (!(rho_step > 0)) bad("RhtOptions.rho_step", rho_step, "must be positive");
  if (!(angle_step_deg >= 0.2 && angle_step_deg <= 15)) bad("RhtOptions.angle_step_deg", angle_step_deg, "must be within [0.2, 15] degrees");
  if (accumulator_threshold < 2 || accumulator_threshold > 60000) bad("RhtOptions.accumulator_threshold", accumulator_threshold, "must be within [2, 60000]");
  if (max_iterations < 1) bad("RhtOptions.max_iterations", static_cast<double>(max_iterations), "must be positive");
  if (stall_iterations < 1) bad("RhtOptions.stall_iterations", static_cast<double>(stall_iterations), "must be positive");
  if (max_rejections < 1) bad("RhtOptions.max_rejections", max_rejections, "must be positive");
  if (!(block == 0 || (block >= 2 && block <= 1000))) bad("RhtOptions.block", block, "must be 0 (one accumulator) or within [2, 1000] m");
}

void RansacOptions::check() const {
  fit.check("RansacOptions");
  if (!(max_point_distance > 0)) bad("RansacOptions.max_point_distance", max_point_distance, "must be positive");
  if (iterations < 1) bad("RansacOptions.iterations", iterations, "must be positive");
  if (score_samples < 10) bad("RansacOptions.score_samples", score_samples, "must be at least 10");
  if (max_failures < 1) bad("RansacOptions.max_failures", max_failures, "must be positive");
}

std::string PlanesSummary::brief() const {
  std::ostringstream s;
  s << method << ": " << points << " points, " << iterations << " iterations, " << candidates << " candidates, stop: " << stop_reason
    << ", " << points_unassigned << " unassigned, " << seconds << " s";
  return s.str();
}

namespace planes {

namespace {
std::uint64_t cell_key(const std::array<std::int64_t, 3>& c) {
  return (static_cast<std::uint64_t>(c[0] + (1 << 20)) << 42) | (static_cast<std::uint64_t>(c[1] + (1 << 20)) << 21) |
         static_cast<std::uint64_t>(c[2] + (1 << 20));
}

// key -> id, open addressing (a std::unordered_map node per cell and a lookup per point were
// most of the pool's making).
class CellIds {
 public:
  explicit CellIds(std::size_t expect) {
    std::size_t cap = 1024;
    while (cap < 2 * expect) cap *= 2;
    keys_.assign(cap, kEmpty), ids_.resize(cap);
  }
  // The id of key, or `fresh` stored for it (then *inserted is true).
  std::uint32_t emplace(std::uint64_t key, std::uint32_t fresh, bool& inserted) {
    if (2 * (size_ + 1) > keys_.size()) grow();
    std::size_t mask = keys_.size() - 1, h = slot(key) & mask;
    while (keys_[h] != kEmpty && keys_[h] != key) h = (h + 1) & mask;
    inserted = keys_[h] == kEmpty;
    if (inserted) keys_[h] = key, ids_[h] = fresh, ++size_;
    return ids_[h];
  }

 private:
  static constexpr std::uint64_t kEmpty = ~0ull;  // no cell_key: its fields are 21 bits
  static std::uint64_t slot(std::uint64_t k) {
    k ^= k >> 31;
    k *= 0x9e3779b97f4a7c15ull;
    return k ^ (k >> 29);
  }
  void grow() {
    std::vector<std::uint64_t> k(keys_.size() * 2, kEmpty);
    std::vector<std::uint32_t> v(k.size());
    const std::size_t mask = k.size() - 1;
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      if (keys_[i] == kEmpty) continue;
      std::size_t h = slot(keys_[i]) & mask;
      while (k[h] != kEmpty) h = (h + 1) & mask;
      k[h] = keys_[i], v[h] = ids_[i];
    }
    keys_.swap(k), ids_.swap(v);
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> ids_;
  std::size_t size_ = 0;
};
}  // namespace

namespace {
// fn(part, begin, end) over [0, n) cut into one range a core (few: each part's output is
// joined in order, so the result is one thread's).
template <class F>
void by_parts(std::size_t n, std::size_t parts, F&& fn) {
  const std::size_t per = (n + parts - 1) / parts;
  parallel_for(parts, static_cast<int>(parts), [&](std::size_t t) { fn(t, std::min(n, t * per), std::min(n, (t + 1) * per)); });
}
std::size_t parts_for(std::size_t n) { return n < 65536 ? 1 : static_cast<std::size_t>(thread_count(0)); }
void join(std::vector<std::vector<std::uint32_t>>& parts, std::vector<std::uint32_t>& out) {
  std::size_t total = 0;
  for (auto& q : parts) total += q.size();
  out.clear(), out.reserve(total);
  for (auto& q : parts) out.insert(out.end(), q.begin(), q.end());
}
}  // namespace

Pool::Pool(const PointCloud& c, double cell_size) : cell(cell_size) {
  const std::size_t n = c.size();
  for (std::size_t i = 0; i < n; ++i) {
    const float* q = c.local(i);
    centre += Eigen::Vector3d(q[0], q[1], q[2]);
  }
  if (n) centre /= static_cast<double>(n);
  // Cells in first-seen order (scan order keeps some locality), then a counting sort by cell.
  const double inv = 1.0 / cell;
  CellIds id(std::max<std::size_t>(1024, n / 64));
  std::vector<std::uint32_t> cloud_cell(n);
  std::vector<Eigen::Vector3f> local(n);
  // The positions on every core, the cell ids in order on this one; consecutive points share
  // a cell more often than not, so the last key is tried first.
  const std::size_t nt = static_cast<std::size_t>(thread_count(0));
  by_parts(n, nt, [&](std::size_t, std::size_t i0, std::size_t i1) {
    for (std::size_t i = i0; i < i1; ++i) {
      const float* q = c.local(i);
      local[i] = (Eigen::Vector3d(q[0], q[1], q[2]) - centre).cast<float>();
    }
  });
  std::uint64_t last = ~0ull;  // no cell_key: its fields are 21 bits
  std::uint32_t last_id = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::array<std::int64_t, 3> g{static_cast<std::int64_t>(std::floor(local[i].x() * inv)),
                                        static_cast<std::int64_t>(std::floor(local[i].y() * inv)),
                                        static_cast<std::int64_t>(std::floor(local[i].z() * inv))};
    const std::uint64_t k = cell_key(g);
    if (k != last) {
      bool fresh;
      last = k, last_id = id.emplace(k, static_cast<std::uint32_t>(cell_coord.size()), fresh);
      if (fresh) cell_coord.push_back(g);
    }
    cloud_cell[i] = last_id;
  }
  // Counted and scattered by parts on every core: in every cell a part's points go after the
  // earlier parts' (the order of one thread).
  std::vector<std::vector<std::uint32_t>> fill(nt, std::vector<std::uint32_t>(cell_coord.size(), 0));
  by_parts(n, nt, [&](std::size_t t, std::size_t i0, std::size_t i1) {
    for (std::size_t i = i0; i < i1; ++i) ++fill[t][cloud_cell[i]];
  });
  cell_start.assign(cell_coord.size() + 1, 0);
  for (std::size_t k = 0; k < cell_coord.size(); ++k) {
    std::uint32_t at = cell_start[k];
    for (auto& f : fill) {
      const std::uint32_t cnt = f[k];
      f[k] = at, at += cnt;
    }
    cell_start[k + 1] = at;
  }
  p.resize(n);
  cloud_index.resize(n);
  cell_of.resize(n);
  by_parts(n, nt, [&](std::size_t t, std::size_t i0, std::size_t i1) {
    std::vector<std::uint32_t>& f = fill[t];
    for (std::size_t i = i0; i < i1; ++i) {
      const std::uint32_t j = f[cloud_cell[i]]++;
      p[j] = local[i];
      cloud_index[j] = static_cast<std::uint32_t>(i);
      cell_of[j] = cloud_cell[i];
    }
  });
  alive.resize(n);
  pos.resize(n);
  mute.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) alive[i] = static_cast<std::uint32_t>(i), pos[i] = static_cast<std::int32_t>(i);
  voters = alive;
  vpos = pos;
}

namespace {
void unlist(std::vector<std::uint32_t>& list, std::vector<std::int32_t>& at, std::uint32_t i) {
  const std::int32_t k = at[i];
  if (k < 0) return;
  const std::uint32_t last = list.back();
  list[k] = last;
  at[last] = k;
  list.pop_back();
  at[i] = -1;
}
}  // namespace

void Pool::remove(std::uint32_t i) {
  unlist(alive, pos, i);
  unlist(voters, vpos, i);
  mute[i] = 1;
}

void Pool::spend(std::uint32_t i) {
  unlist(voters, vpos, i);
  mute[i] = 1;
}

NeighbourGrid::NeighbourGrid(const Pool& pool) : cell_(pool.cell) {
  const auto& coords = pool.cell_coord;
  std::unordered_map<std::uint64_t, std::uint32_t> id;
  id.reserve(coords.size());
  for (std::uint32_t k = 0; k < coords.size(); ++k) id.emplace(cell_key(coords[k]), k);
  neigh_start_.assign(1, 0);
  for (const auto& c : coords) {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = id.find(cell_key({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it != id.end()) neigh_.push_back(it->second);
        }
    neigh_start_.push_back(static_cast<std::uint32_t>(neigh_.size()));
  }
  for (const auto& c : coords) centre_.emplace_back((c[0] + 0.5) * cell_, (c[1] + 0.5) * cell_, (c[2] + 0.5) * cell_);
  cell_start_.assign(coords.size() + 1, 0);
  compact(pool);
}

std::vector<std::uint32_t> NeighbourGrid::gather(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol) const {
  const double reach = tol + 0.5 * cell_ * (std::fabs(n.x()) + std::fabs(n.y()) + std::fabs(n.z()));
  // By ranges of cells on every core (a floor's gather is a million points), joined in order.
  std::vector<std::vector<std::uint32_t>> part(parts_for(centre_.size()));
  by_parts(centre_.size(), part.size(), [&](std::size_t t, std::size_t c0, std::size_t c1) {
    std::vector<std::uint32_t>& out = part[t];
    for (std::size_t c = c0; c < c1; ++c) {
      if (std::fabs(n.dot(centre_[c]) - rho) > reach) continue;
      for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
        const std::uint32_t i = cell_pts_[k];
        if (pool.pos[i] >= 0 && std::fabs(n.dot(pool.at(i)) - rho) <= tol) out.push_back(i);
      }
    }
  });
  std::vector<std::uint32_t> out;
  join(part, out);
  return out;  // in cell order: deterministic, not sorted
}

std::vector<std::uint32_t> NeighbourGrid::gather_near(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol,
                                                      const Eigen::Vector3d& centre, double radius) const {
  const double reach = tol + 0.5 * cell_ * (std::fabs(n.x()) + std::fabs(n.y()) + std::fabs(n.z()));
  const double r2 = (radius + cell_) * (radius + cell_);
  std::vector<std::uint32_t> out;
  for (std::size_t c = 0; c < centre_.size(); ++c) {
    if ((centre_[c] - centre).squaredNorm() > r2 || std::fabs(n.dot(centre_[c]) - rho) > reach) continue;
    for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const std::uint32_t i = cell_pts_[k];
      if (pool.pos[i] >= 0 && std::fabs(n.dot(pool.at(i)) - rho) <= tol) out.push_back(i);
    }
  }
  return out;
}

void NeighbourGrid::compact(const Pool& pool) {
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  for (std::uint32_t i : pool.alive) ++cell_start_[pool.cell_of[i] + 1];
  for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  cell_pts_.resize(pool.alive.size());
  // Ascending point order inside each cell keeps the result independent of pool order.
  for (std::uint32_t i = 0; i < pool.pos.size(); ++i)
    if (pool.pos[i] >= 0) cell_pts_[fill[pool.cell_of[i]]++] = i;
}

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::accepted: return "accepted";
    case Verdict::tiny: return "tiny";
    case Verdict::non_planar: return "non_planar";
    case Verdict::small_patch: return "small_patch";
  }
  return "?";
}

namespace {

struct Fit {
  Eigen::Vector3d n, c, u, v;
  double rho = 0, planarity = 0;
};

// One pass over the points (moments about the pool origin, in double: the points are
// centred on the cloud, so the cancellation costs nothing at centimetre thickness).
template <class Idx>
Fit pca(const Pool& pool, const Idx& idx) {
  double sx = 0, sy = 0, sz = 0, xx = 0, xy = 0, xz = 0, yy = 0, yz = 0, zz = 0;
  for (auto i : idx) {
    const Eigen::Vector3f& q = pool.p[i];
    const double x = q.x(), y = q.y(), z = q.z();
    sx += x, sy += y, sz += z;
    xx += x * x, xy += x * y, xz += x * z, yy += y * y, yz += y * z, zz += z * z;
  }
  Fit f;
  const double n = static_cast<double>(idx.size());
  f.c = Eigen::Vector3d(sx, sy, sz) / n;
  Eigen::Matrix3d C;
  C << xx / n, xy / n, xz / n, xy / n, yy / n, yz / n, xz / n, yz / n, zz / n;
  C -= f.c * f.c.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  f.n = es.eigenvectors().col(0);
  f.v = es.eigenvectors().col(1);
  f.u = es.eigenvectors().col(2);
  const double tot = es.eigenvalues().sum();
  f.planarity = tot > 0 ? std::max(0.0, es.eigenvalues()(0)) / tot : 0;
  f.rho = f.n.dot(f.c);
  return f;
}

// Occupied cells of a grid in the plane: a dense id array when the extent allows (the common
// case, no hashing per point), a hash map for huge sparse extents.
class CellIndex {
 public:
  CellIndex(std::int64_t a0, std::int64_t b0, std::int64_t a1, std::int64_t b1, std::size_t points)
      : a0_(a0), b0_(b0), w_(a1 - a0 + 1), h_(b1 - b0 + 1) {
    const double cells = static_cast<double>(w_) * static_cast<double>(h_);
    dense_ = cells <= std::max(4.0e6, 8.0 * static_cast<double>(points));
    if (dense_) id_.assign(static_cast<std::size_t>(w_ * h_), -1);
  }
  // The id of cell (a, b), or -1.
  std::int32_t find(std::int64_t a, std::int64_t b) const {
    if (a < a0_ || b < b0_ || a - a0_ >= w_ || b - b0_ >= h_) return -1;
    if (dense_) return id_[static_cast<std::size_t>((b - b0_) * w_ + (a - a0_))];
    auto it = map_.find(key(a, b));
    return it == map_.end() ? -1 : it->second;
  }
  std::int32_t insert(std::int64_t a, std::int64_t b) {
    std::int32_t fresh = static_cast<std::int32_t>(coords.size());
    if (dense_) {
      std::int32_t& slot = id_[static_cast<std::size_t>((b - b0_) * w_ + (a - a0_))];
      if (slot >= 0) return slot;
      slot = fresh;
    } else {
      auto [it, ok] = map_.emplace(key(a, b), fresh);
      if (!ok) return it->second;
    }
    coords.push_back({a, b});
    return fresh;
  }
  std::vector<std::array<std::int64_t, 2>> coords;

 private:
  static std::uint64_t key(std::int64_t a, std::int64_t b) {
    return (static_cast<std::uint64_t>(a + (1ll << 31)) << 32) ^ static_cast<std::uint64_t>(b + (1ll << 31));
  }
  std::int64_t a0_, b0_, w_, h_;
  bool dense_ = false;
  std::vector<std::int32_t> id_;
  std::unordered_map<std::uint64_t, std::int32_t> map_;
};

// Robust tightening around the densest layer: clutter a centimetre or two off a wall (a
// whiteboard) makes the residuals bimodal and would pull the wall towards it. Take the
// mode of the residual histogram, a band of 3 sigma (MAD near the mode), refit. `pts` keeps
// its order (a subsequence of what it was).
void tighten(const Pool& pool, const PlaneFitOptions& opt, std::vector<std::uint32_t>& pts, Fit& f, int rounds, int min_keep) {
  // One fine histogram (20 bins per coarse bin of tol/20) gives both the mode and the MAD
  // around it to 0.05 mm, without sorting residuals.
  std::vector<float> res;
  for (int round = 0; round < rounds; ++round) {
    const double tol = opt.distance_tolerance, bin = tol / 20;
    const Eigen::Vector3f nf = f.n.cast<float>();
    const float rf = static_cast<float>(f.rho), scale = static_cast<float>(20 / bin);
    res.resize(pts.size());
    // Residuals and counts by parts on every core (integer counts: the same sums).
    const std::size_t parts = parts_for(pts.size());
    std::vector<std::array<int, 41 * 20>> fines(parts);
    by_parts(pts.size(), parts, [&](std::size_t t, std::size_t k0, std::size_t k1) {
      std::array<int, 41 * 20>& fine = fines[t];
      fine.fill(0);
      for (std::size_t k = k0; k < k1; ++k) {
        res[k] = nf.dot(pool.p[pts[k]]) - rf;
        const float x = res[k] * scale + 20.5f * 20;  // fine index; coarse bin b = x / 20 is round(r / bin) + 20
        if (x >= 0 && x < 41 * 20) ++fine[static_cast<int>(x)];
      }
    });
    std::array<int, 41 * 20> fine = fines[0];
    for (std::size_t t = 1; t < parts; ++t)
      for (int q = 0; q < 41 * 20; ++q) fine[q] += fines[t][q];
    std::array<int, 41> hist{};
    for (int q = 0; q < 41 * 20; ++q) hist[q / 20] += fine[q];
    int peak = 20, best_sum = -1;
    for (int b = 2; b <= 38; ++b) {
      int sum = 0;
      for (int q = b - 2; q <= b + 2; ++q) sum += hist[q];
      if (sum > best_sum) best_sum = sum, peak = b;
    }
    const float mode = static_cast<float>((peak - 20) * bin);
    // Fine bins 20·peak + 9 − j and 20·peak + 10 + j hold |r − mode| in [j, j + 1) fine widths.
    std::array<int, 200> folded{};
    int total = 0;
    for (int j = 0; j < 200; ++j) {
      const int lo = 20 * peak + 9 - j, hi = 20 * peak + 10 + j;
      folded[j] = (lo >= 0 ? fine[lo] : 0) + (hi < 41 * 20 ? fine[hi] : 0);
      total += folded[j];
    }
    if (total == 0) break;
    int j = 0;
    for (int acc = 0; j < 200; ++j)
      if ((acc += folded[j]) * 2 >= total) break;
    const double mad = (j + 0.5) * bin / 20;
    const double band = std::clamp(3 * 1.4826 * mad, 0.25 * tol, tol);
    std::vector<std::vector<std::uint32_t>> kept_by(parts);
    by_parts(pts.size(), parts, [&](std::size_t t, std::size_t k0, std::size_t k1) {
      for (std::size_t k = k0; k < k1; ++k)
        if (std::fabs(res[k] - mode) <= band) kept_by[t].push_back(pts[k]);
    });
    std::vector<std::uint32_t> kept;
    join(kept_by, kept);
    if (static_cast<int>(kept.size()) < min_keep) break;
    const bool same = kept.size() == pts.size();
    pts.swap(kept);
    f = pca(pool, pts);
    if (same) break;
  }
}

}  // namespace

void HullJob::make(Plane& out) const {
  auto to3 = [&](const P2& q) {
    const Eigen::Vector3d w = origin + q[0] * u + q[1] * v;
    return std::array<double, 3>{w.x(), w.y(), w.z()};
  };
  out.convex_hull.clear(), out.outline.clear();
  for (auto& q : convex_hull_2d(rim_inliers)) out.convex_hull.push_back(to3(q));
  auto loops = alpha_shape_loops(cell_means, alpha2);
  if (!loops.empty())
    for (auto& q : loops[0]) out.outline.push_back(to3(q));
}

struct HullMaker::State {
  std::mutex m;
  std::condition_variable cv;
  std::deque<std::pair<std::size_t, HullJob>> queue;
  std::vector<std::pair<std::size_t, Plane>> made;  // hulls only
  std::exception_ptr error;
  bool closing = false;
  std::thread thread;
  void run() {
    for (;;) {
      std::pair<std::size_t, HullJob> job;
      {
        std::unique_lock<std::mutex> l(m);
        cv.wait(l, [&] { return closing || !queue.empty(); });
        if (queue.empty()) return;
        job = std::move(queue.front());
        queue.pop_front();
      }
      Plane h;
      try {
        if (!error) job.second.make(h);
      } catch (...) {
        std::lock_guard<std::mutex> l(m);
        if (!error) error = std::current_exception();
      }
      std::lock_guard<std::mutex> l(m);
      made.emplace_back(job.first, std::move(h));
    }
  }
};

HullMaker::HullMaker() : s_(std::make_unique<State>()) {
  if (thread_count(0) > 1) s_->thread = std::thread([this] { s_->run(); });
}

HullMaker::~HullMaker() {
  if (!s_->thread.joinable()) return;
  {
    std::lock_guard<std::mutex> l(s_->m);
    s_->closing = true;
    s_->queue.clear();  // abandoned (the detection threw): not made
  }
  s_->cv.notify_all();
  s_->thread.join();
}

void HullMaker::add(std::size_t plane, HullJob job) {
  if (!s_->thread.joinable()) {
    Plane h;
    job.make(h);
    s_->made.emplace_back(plane, std::move(h));
    return;
  }
  {
    std::lock_guard<std::mutex> l(s_->m);
    s_->queue.emplace_back(plane, std::move(job));
  }
  s_->cv.notify_one();
}

void HullMaker::finish(std::vector<Plane>& planes) {
  if (s_->thread.joinable()) {
    {
      std::lock_guard<std::mutex> l(s_->m);
      s_->closing = true;
    }
    s_->cv.notify_all();
    s_->thread.join();
  }
  if (s_->error) std::rethrow_exception(s_->error);
  for (auto& [k, h] : s_->made) planes[k].convex_hull = std::move(h.convex_hull), planes[k].outline = std::move(h.outline);
  s_->made.clear();
}

Verdict grow_plane(const Pool& pool, const NeighbourGrid& grid, std::uint32_t seed, Eigen::Vector3d n, double rho,
                   const PlaneFitOptions& opt, const PointCloud& cloud, Plane& out, std::vector<std::uint32_t>& rejected,
                   HullJob* hulls) {
  auto reject = [&](Verdict v, std::vector<std::uint32_t>& pts) {
    rejected.swap(pts);
    return v;
  };
  std::vector<std::uint32_t> in = grid.gather_near(pool, n, rho, opt.distance_tolerance, pool.at(seed), 1.0);
  if (static_cast<int>(in.size()) < 3) return reject(Verdict::tiny, in);
  Fit f = pca(pool, in);
  // The seed may sit on a whiteboard or a door leaf just off a wall: fit the dominant layer
  // of the neighbourhood, or the global gather inherits a tilt from the mixture.
  tighten(pool, opt, in, f, 1, 3);
  in = grid.gather(pool, f.n, f.rho, opt.distance_tolerance);
  if (static_cast<int>(in.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  f = pca(pool, in);
  in = grid.gather(pool, f.n, f.rho, opt.distance_tolerance);
  if (static_cast<int>(in.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  f = pca(pool, in);
  // Largest connected patch on a grid in the plane; the rest stay in the pool. Two 8-adjacent
  // cells connect only if their mean residuals differ by at most half the tolerance: a plane
  // tilted just enough to graze both a wall and a door leaf 4 cm behind it is one layer in
  // the gather but a step of centimetres between neighbouring cells.
  const double cell = opt.patch_cell, step = opt.distance_tolerance / 2;
  std::vector<std::array<std::int64_t, 2>> ab(in.size());
  std::vector<float> h(in.size());
  std::int64_t a0 = INT64_MAX, b0 = INT64_MAX, a1 = INT64_MIN, b1 = INT64_MIN;
  {
    const std::size_t parts = parts_for(in.size());
    std::vector<std::array<std::int64_t, 4>> box(parts, {INT64_MAX, INT64_MAX, INT64_MIN, INT64_MIN});
    by_parts(in.size(), parts, [&](std::size_t t, std::size_t k0, std::size_t k1) {
      auto& [pa0, pb0, pa1, pb1] = box[t];
      for (std::size_t k = k0; k < k1; ++k) {
        const Eigen::Vector3d d = pool.at(in[k]) - f.c;
        ab[k] = {static_cast<std::int64_t>(std::floor(d.dot(f.u) / cell)), static_cast<std::int64_t>(std::floor(d.dot(f.v) / cell))};
        h[k] = static_cast<float>(d.dot(f.n));
        pa0 = std::min(pa0, ab[k][0]), pa1 = std::max(pa1, ab[k][0]), pb0 = std::min(pb0, ab[k][1]), pb1 = std::max(pb1, ab[k][1]);
      }
    });
    for (auto& [pa0, pb0, pa1, pb1] : box) a0 = std::min(a0, pa0), b0 = std::min(b0, pb0), a1 = std::max(a1, pa1), b1 = std::max(b1, pb1);
  }
  CellIndex cells(a0, b0, a1, b1, in.size());
  std::vector<std::int32_t> cell_of(in.size());
  for (std::size_t k = 0; k < in.size(); ++k) cell_of[k] = cells.insert(ab[k][0], ab[k][1]);
  const std::size_t ncells = cells.coords.size();
  std::vector<std::uint32_t> cell_count(ncells, 0);
  std::vector<float> cell_h(ncells, 0);
  for (std::size_t k = 0; k < in.size(); ++k) ++cell_count[cell_of[k]], cell_h[cell_of[k]] += h[k];
  for (std::size_t c = 0; c < ncells; ++c) cell_h[c] /= static_cast<float>(cell_count[c]);
  std::vector<std::int32_t> comp(ncells, -1);
  std::int32_t best = -1;
  std::size_t best_n = 0, best_cells = 0;
  std::vector<std::int32_t> stack;
  for (std::size_t c0 = 0; c0 < ncells; ++c0) {
    if (comp[c0] >= 0) continue;
    const std::int32_t id = static_cast<std::int32_t>(c0);
    std::size_t np = 0, nc = 0;
    comp[c0] = id;
    stack.push_back(id);
    while (!stack.empty()) {
      const std::int32_t c = stack.back();
      stack.pop_back();
      np += cell_count[c];
      ++nc;
      const auto [a, b] = cells.coords[c];
      for (int da = -1; da <= 1; ++da)
        for (int db = -1; db <= 1; ++db) {
          const std::int32_t q = (da || db) ? cells.find(a + da, b + db) : -1;
          if (q >= 0 && comp[q] < 0 && std::fabs(cell_h[q] - cell_h[c]) <= step) comp[q] = id, stack.push_back(q);
        }
    }
    if (np > best_n) best_n = np, best = id, best_cells = nc;
  }
  std::vector<std::uint32_t> patch;
  patch.reserve(best_n);
  for (std::size_t k = 0; k < in.size(); ++k)
    if (comp[cell_of[k]] == best) patch.push_back(in[k]);
  // No sizable connected support: the whole gathered layer is scattered leftovers.
  if (static_cast<int>(patch.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  const double area = static_cast<double>(best_cells) * cell * cell;
  if (area < opt.min_area) return reject(Verdict::small_patch, in);
  std::vector<std::uint32_t> region = patch;  // before the robust band: its tails are spent on success
  f = pca(pool, patch);
  tighten(pool, opt, patch, f, 2, opt.min_inliers);
  double sq = 0;
  double u0 = 1e300, u1 = -1e300, v0 = 1e300, v1 = -1e300;
  for (auto i : patch) {
    Eigen::Vector3d d = pool.at(i) - f.c;
    const double h = d.dot(f.n), u = d.dot(f.u), v = d.dot(f.v);
    sq += h * h;
    u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
  }
  const double rms = std::sqrt(sq / patch.size());
  if (rms > opt.max_rms) return reject(Verdict::non_planar, patch);

  // World frame; the normal faces the centroid of the whole cloud (into a room).
  const auto& off = cloud.offset();
  const Eigen::Vector3d base = Eigen::Vector3d(off[0], off[1], off[2]) + pool.centre;
  if (f.n.dot(-f.c) < 0) f.n = -f.n, f.v = -f.v;  // keep (u, v, n) right-handed
  const Eigen::Vector3d cw = base + f.c;
  out.normal = {f.n.x(), f.n.y(), f.n.z()};
  out.d = -f.n.dot(cw);
  out.centroid = {cw.x(), cw.y(), cw.z()};
  out.axis_u = {f.u.x(), f.u.y(), f.u.z()};
  out.axis_v = {f.v.x(), f.v.y(), f.v.z()};
  out.rms = rms;
  out.planarity = f.planarity;
  out.extent = {u1 - u0, v1 - v0};
  out.area = area;
  // Noise tails of an accepted plane (outside the robust band, inside the tolerance) would
  // keep voting for the same plane: they are spent. `rejected` carries them out. Both lists
  // are in gather order, `patch` a subsequence of `region`.
  rejected.clear();
  for (std::size_t k = 0, j = 0; k < region.size(); ++k) {
    if (j < patch.size() && patch[j] == region[k]) ++j;
    else rejected.push_back(region[k]);
  }
  // Hulls from the patch's cells. A cell whose 8 neighbours are all in the patch cannot hold a
  // convex hull vertex (a corner neighbour lies beyond it in every direction), and the alpha
  // shape's outer boundary depends only on cells near the patch's edge (checked against the
  // full cell set on the generated scenes); a big floor is mostly interior cells, so both
  // hulls work on the rim only.
  auto in_patch = [&](std::int64_t a, std::int64_t b) {
    const std::int32_t q = cells.find(a, b);
    return q >= 0 && comp[q] == best;
  };
  auto near_edge = [&](std::size_t c, int r) {  // a cell outside the patch within Chebyshev distance r
    const auto [a, b] = cells.coords[c];
    for (int da = -r; da <= r; ++da)
      for (int db = -r; db <= r; ++db)
        if (!in_patch(a + da, b + db)) return true;
    return false;
  };
  constexpr int kOutlineRim = 3;  // 2 gave the full set's outline on every scene tried
  std::vector<std::uint8_t> rim(ncells, 0);  // 1: hull and outline rim, 2: outline rim only
  by_parts(ncells, parts_for(ncells), [&](std::size_t, std::size_t c0, std::size_t c1) {
    for (std::size_t c = c0; c < c1; ++c)
      if (comp[c] == best) rim[c] = near_edge(c, 1) ? 1 : near_edge(c, kOutlineRim) ? 2 : 0;
  });
  HullJob own;
  HullJob& job = hulls ? *hulls : own;
  job = HullJob();
  std::vector<P2>& proj = job.rim_inliers;            // final inliers in hull-rim cells
  std::vector<double> cu(ncells, 0), cv(ncells, 0);  // sums over the region's points per cell
  for (std::size_t k = 0, j = 0; k < in.size(); ++k) {
    const bool final_inlier = j < patch.size() && patch[j] == in[k];  // patch is a subsequence of in
    j += final_inlier;
    const std::int32_t c = cell_of[k];
    if (!rim[c]) continue;
    const Eigen::Vector3d d = pool.at(in[k]) - f.c;
    const double u = d.dot(f.u), v = d.dot(f.v);
    cu[c] += u, cv[c] += v;
    if (final_inlier && rim[c] == 1) proj.push_back({u, v});
  }
  // Concave outline from the occupied patch cells (one point per cell: its mean).
  std::vector<P2>& cc = job.cell_means;
  for (std::size_t c = 0; c < ncells; ++c)
    if (rim[c]) cc.push_back({cu[c] / cell_count[c], cv[c] / cell_count[c]});
  std::sort(cc.begin(), cc.end());
  const double alpha = opt.outline_alpha > 0 ? opt.outline_alpha : 2 * cell;
  job.alpha2 = alpha * alpha, job.origin = cw, job.u = f.u, job.v = f.v;
  if (!hulls) job.make(out);
  out.inliers = std::move(patch);
  return Verdict::accepted;
}

PlanesResult finish(std::vector<Plane> planes, PlanesSummary s, const Pool& pool) {
  // Inliers as cloud indices in ascending order, in one pass over the cloud (a sort per plane costs more
  // than the detection of a small plane).
  std::vector<std::int32_t> owner(pool.p.size(), -1);
  for (std::size_t k = 0; k < planes.size(); ++k)
    for (auto i : planes[k].inliers) owner[pool.cloud_index[i]] = static_cast<std::int32_t>(k);
  for (auto& p : planes) p.inliers.clear();
  for (std::uint32_t i = 0; i < owner.size(); ++i)
    if (owner[i] >= 0) planes[owner[i]].inliers.push_back(i);
  std::stable_sort(planes.begin(), planes.end(), [](const Plane& a, const Plane& b) { return a.inliers.size() > b.inliers.size(); });
  s.points_unassigned = pool.alive.size();
  if (planes.empty()) s.warnings.push_back(s.method + ": no plane found in " + std::to_string(s.points) + " points (" + s.stop_reason + ")");
  return {std::move(planes), std::move(s)};
}

}  // namespace planes
}  // namespace roomtrace
