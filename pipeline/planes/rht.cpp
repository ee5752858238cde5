// Randomized Hough Transform (Borrmann et al. 2011) with the ball accumulator.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "pipeline/core/parallel.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/planes/plane_common.hpp"

namespace roomtrace {
namespace {

// The far blocks' vote counts by key, open addressing with linear probing: with a node per
// key and a division per lookup, std::unordered_map was half of the sampling loop's own time
// on `large` (the hall spans several blocks). A cleared count keeps its slot at 0, which
// votes exactly like a key never seen.
class SparseVotes {
 public:
  std::uint16_t& at(std::uint64_t key) {
    if (2 * (size_ + 1) > keys_.size()) grow();
    const std::size_t h = find(keys_, key);
    if (keys_[h] == kEmpty) keys_[h] = key, votes_[h] = 0, ++size_;
    return votes_[h];
  }
  void clear(std::uint64_t key) {
    if (keys_.empty()) return;
    const std::size_t h = find(keys_, key);
    if (keys_[h] == key) votes_[h] = 0;
  }

 private:
  // No key: its block would lie 32767 blocks out in both x and y.
  static constexpr std::uint64_t kEmpty = ~0ull;
  static std::size_t find(const std::vector<std::uint64_t>& keys, std::uint64_t key) {
    std::uint64_t k = key ^ (key >> 31);
    k *= 0x9e3779b97f4a7c15ull;
    const std::size_t mask = keys.size() - 1;
    std::size_t h = (k ^ (k >> 29)) & mask;
    while (keys[h] != kEmpty && keys[h] != key) h = (h + 1) & mask;
    return h;
  }
  void grow() {
    std::vector<std::uint64_t> k(std::max<std::size_t>(1 << 16, keys_.size() * 2), kEmpty);
    std::vector<std::uint16_t> v(k.size());
    for (std::size_t i = 0; i < keys_.size(); ++i)
      if (keys_[i] != kEmpty) {
        const std::size_t h = find(k, keys_[i]);
        k[h] = keys_[i], v[h] = votes_[i];
      }
    keys_.swap(k), votes_.swap(v);
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint16_t> votes_;
  std::size_t size_ = 0;
};

// Equal-area cells on the sphere of normals: latitude slices of one step, each with a
// number of longitude bins proportional to its circumference; ρ binned uniformly.
class BallAccumulator {
 public:
  BallAccumulator(double angle_step_rad, double rho_step, double rho_max) : dphi_(angle_step_rad), drho_(rho_step) {
    nphi_ = std::max(1, static_cast<int>(std::lround(M_PI / dphi_)));
    dphi_ = M_PI / nphi_;
    offset_.resize(nphi_ + 1, 0);
    ntheta_.resize(nphi_);
    for (int k = 0; k < nphi_; ++k) {
      const double phi_c = (k + 0.5) * dphi_;
      ntheta_[k] = std::max(1, static_cast<int>(std::lround(2 * M_PI * std::sin(phi_c) / dphi_)));
      offset_[k + 1] = offset_[k] + ntheta_[k];
    }
    nrho_ = static_cast<int>(std::ceil(rho_max / drho_)) + 1;
    votes_.assign(static_cast<std::size_t>(offset_[nphi_]) * nrho_, 0);
  }
  std::size_t cells() const { return votes_.size(); }
  // The cell of the plane n·p = ρ (n unit, ρ >= 0).
  std::size_t cell_of(const Eigen::Vector3d& n, double rho) const {
    const double phi = std::acos(std::clamp(n.z(), -1.0, 1.0));
    double theta = std::atan2(n.y(), n.x());
    if (theta < 0) theta += 2 * M_PI;
    const int k = std::min(nphi_ - 1, static_cast<int>(phi / dphi_));
    const int t = std::min(ntheta_[k] - 1, static_cast<int>(theta / (2 * M_PI) * ntheta_[k]));
    const int r = std::min(nrho_ - 1, static_cast<int>(rho / drho_));
    return static_cast<std::size_t>(offset_[k] + t) * nrho_ + r;
  }
  // Votes in the centre block's dense array; returns the cell's new count.
  int vote(std::size_t cell) {
    if (votes_[cell] < 65535) ++votes_[cell];
    return votes_[cell];
  }
  // The same cells for a plan block other than the centre one (key: block << 32 | cell),
  // kept sparse (a storey has hundreds of blocks, most with a few thousand touched cells).
  int vote_far(std::uint64_t key) {
    std::uint16_t& v = far_.at(key);
    if (v < 65535) ++v;
    return v;
  }
  void clear_cell(std::size_t cell) { votes_[cell] = 0; }
  void clear_far(std::uint64_t key) { far_.clear(key); }

 private:
  double dphi_, drho_;
  int nphi_, nrho_;
  std::vector<int> ntheta_, offset_;
  std::vector<std::uint16_t> votes_;
  SparseVotes far_;
};

// One iteration's triple, drawn from the pool as it stands: a pure function of the
// generator's state and the pool (the sampler's chain of cache misses).
struct Draw {
  std::uint32_t i1;        // the seed point
  std::int32_t i2, i3;     // its neighbours, -1: none found
  std::uint32_t draws;     // generator words used
};

// Draws the triples ahead on a thread of its own while the pool stands still (between two
// candidates: 776,584 iterations and 208 candidates on `large`), so the sampler's cache
// misses overlap the triples' normals and votes. The consumer takes them in order and counts
// the words each used, so at a candidate its own generator is where one thread's would be;
// the draws ahead are thrown away and the thread restarts from there once the pool has
// changed. The planes are those of one thread whatever the timing.
class Drawer {
 public:
  using Fn = std::function<void(std::mt19937_64&, Draw&)>;
  explicit Drawer(Fn draw) : draw_(std::move(draw)), ring_(kRing), thread_([this] { run(); }) {}
  ~Drawer() {
    pause();
    {
      std::lock_guard<std::mutex> l(m_);
      quit_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  // Starts drawing from `from`; the pool must not change until pause().
  void start(const std::mt19937_64& from) {
    head_.store(0, std::memory_order_relaxed), tail_.store(0, std::memory_order_relaxed);
    seen_head_ = 0, taken_ = 0;
    {
      std::lock_guard<std::mutex> l(m_);
      rng_ = from, halt_.store(false, std::memory_order_relaxed), running_.store(true, std::memory_order_relaxed), go_ = true;
    }
    cv_.notify_all();
  }
  // The next draw (waits for it).
  const Draw& next() {
    if (taken_ == seen_head_)
      for (int spins = 0; (seen_head_ = head_.load(std::memory_order_acquire)) == taken_; ++spins)
        if (spins > 64) std::this_thread::yield();
    const Draw& d = ring_[taken_ % kRing];
    ++taken_;
    // The slot before this one is free again; told in batches (the counter's cache line
    // moves between the cores each time it is written).
    if ((taken_ & (kBatch - 1)) == 0) tail_.store(taken_ - 1, std::memory_order_release);
    return d;
  }
  // Returns once the thread reads the pool no more.
  void pause() {
    halt_.store(true, std::memory_order_relaxed);
    while (running_.load(std::memory_order_acquire)) std::this_thread::yield();
  }

 private:
  // Small: the draws ahead of a candidate are thrown away (208 times on `large`).
  static constexpr std::size_t kRing = 512, kBatch = 64;
  void run() {
    for (;;) {
      std::mt19937_64 rng;
      {
        std::unique_lock<std::mutex> l(m_);
        cv_.wait(l, [&] { return go_ || quit_; });
        if (quit_) return;
        go_ = false, rng = rng_;
      }
      std::size_t h = 0, free_to = kRing;
      while (!halt_.load(std::memory_order_relaxed)) {
        if (h >= free_to) {
          free_to = tail_.load(std::memory_order_acquire) + kRing;
          if (h >= free_to) {
            std::this_thread::yield();
            continue;
          }
        }
        draw_(rng, ring_[h % kRing]);
        if ((++h & 15) == 0) head_.store(h, std::memory_order_release);
        else if (h < 16) head_.store(h, std::memory_order_release);  // the first ones at once: the consumer waits after a restart
      }
      running_.store(false, std::memory_order_release);
    }
  }
  Fn draw_;
  std::vector<Draw> ring_;
  alignas(64) std::atomic<std::size_t> head_{0};  // draws made
  alignas(64) std::atomic<std::size_t> tail_{0};  // draws taken (in batches)
  alignas(64) std::atomic<bool> halt_{false}, running_{false};
  std::size_t seen_head_ = 0, taken_ = 0;  // the consumer's
  std::mutex m_;
  std::condition_variable cv_;
  bool go_ = false, quit_ = false;
  std::mt19937_64 rng_;
  std::thread thread_;
};

// A generator that counts the words drawn from it.
struct Counted {
  using result_type = std::uint64_t;
  std::mt19937_64& g;
  unsigned n = 0;
  std::uint64_t operator()() { return ++n, g(); }
};

}  // namespace

PlanesResult detect_planes_rht(const PointCloud& cloud, const RhtOptions& opt, const Context& ctx) {
  opt.check();
  const double t0 = now_seconds();
  PlanesSummary sum;
  sum.method = "planes.rht";
  sum.points = cloud.size();
  planes::Pool pool(cloud, opt.max_point_distance / 2);
  std::vector<Plane> out;
  planes::HullMaker hulls;
  if (cloud.size() < 3 || static_cast<int>(cloud.size()) < opt.fit.min_inliers) {
    sum.stop_reason = "too few points";
    sum.seconds = now_seconds() - t0;
    return planes::finish(std::move(out), std::move(sum), pool);
  }
  // Votes are collected per plan block, ρ measured from the block's centre: a triple's normal
  // is off by a degree or so, which moves ρ by |p| · 0.02, so far from one centre a storey's
  // walls would smear over many ρ cells and never reach the threshold. The centre block
  // (around the cloud's centre) is the classic global accumulator.
  const double B = opt.block > 0 ? opt.block : 1e9;
  double rho_max = 0;
  for (const auto& p : pool.p) rho_max = std::max(rho_max, static_cast<double>(p.norm()));
  rho_max = std::min(rho_max, B * 0.71 + 10.0);  // the reach of a block: half its diagonal and the storey's height
  BallAccumulator acc(opt.angle_step_deg * M_PI / 180, opt.rho_step, rho_max);
  planes::NeighbourGrid grid(pool);
  std::mt19937_64 rng(opt.random_seed);
  const double dmin2 = opt.min_point_distance * opt.min_point_distance, dmax2 = opt.max_point_distance * opt.max_point_distance;
  std::int64_t since_plane = 0;
  int rejections = 0;
  auto draw = [&](std::mt19937_64& g, Draw& d) {
    Counted rng{g};
    if (pool.voters.size() < 3) return void(d.draws = 0);  // never taken: the loop stops first
    d.i1 = pool.voters[rng() % pool.voters.size()];
    d.i2 = static_cast<std::int32_t>(grid.sample_near(d.i1, rng, pool)), d.i3 = static_cast<std::int32_t>(grid.sample_near(d.i1, rng, pool));
    d.draws = rng.n;
  };
  // Two cores or more: the draws on a thread of their own (the same draws, see Drawer).
  std::unique_ptr<Drawer> ahead;
  if (thread_count(0) > 1) ahead = std::make_unique<Drawer>(draw);
  bool drawing = false;  // ahead's thread runs (from `rng` plus `used` words)
  unsigned long long used = 0;
  Draw one;
  for (;;) {
    if (sum.iterations >= opt.max_iterations) { sum.stop_reason = "max_iterations"; break; }
    if (since_plane >= opt.stall_iterations) { sum.stop_reason = "stalled (no plane in stall_iterations triples)"; break; }
    if (rejections >= opt.max_rejections) { sum.stop_reason = "max_rejections"; break; }
    if (static_cast<int>(out.size()) >= opt.fit.max_planes) { sum.stop_reason = "max_planes"; break; }
    if (static_cast<int>(pool.alive.size()) < opt.fit.min_inliers || pool.voters.size() < 3) { sum.stop_reason = "few points left"; break; }
    ++sum.iterations, ++since_plane;
    // Progress: the share of the points explained by planes so far (the run stops before all are).
    if ((sum.iterations & 0x3ff) == 0) {
      ctx.check_cancel();
      ctx.progress("planes.rht", 100.0 * (1.0 - static_cast<double>(pool.alive.size()) / static_cast<double>(cloud.size())));
    }
    if (ahead && !drawing) ahead->start(rng), drawing = true, used = 0;
    const Draw& d = ahead ? ahead->next() : (draw(rng, one), one);
    used += d.draws;
    const std::uint32_t i1 = d.i1;
    const std::int32_t i2 = d.i2, i3 = d.i3;
    if (i2 < 0 || i3 < 0 || i2 == i3) continue;
    const Eigen::Vector3d p1 = pool.at(i1), p2 = pool.at(i2), p3 = pool.at(i3);
    // Distance criterion: all three pairwise distances within [min, max].
    const double d12 = (p1 - p2).squaredNorm(), d13 = (p1 - p3).squaredNorm(), d23 = (p2 - p3).squaredNorm();
    if (d12 < dmin2 || d13 < dmin2 || d23 < dmin2 || d12 > dmax2 || d13 > dmax2 || d23 > dmax2) continue;
    Eigen::Vector3d n = (p3 - p2).cross(p1 - p2);
    const double len = n.norm();
    if (len < 1e-9) continue;  // collinear
    n /= len;
    const double bx = std::floor(p1.x() / B + 0.5), by = std::floor(p1.y() / B + 0.5);
    const bool centre_block = bx == 0 && by == 0;
    double rho = n.dot(p1 - Eigen::Vector3d(bx * B, by * B, 0));
    if (rho < 0) n = -n, rho = -rho;
    const std::size_t cell = acc.cell_of(n, rho);
    const std::uint64_t block = (static_cast<std::uint64_t>(static_cast<std::int64_t>(bx) + 32768) & 0xffff) << 16 |
                                (static_cast<std::uint64_t>(static_cast<std::int64_t>(by) + 32768) & 0xffff);
    const std::uint64_t key = block << 32 | cell;
    if ((centre_block ? acc.vote(cell) : acc.vote_far(key)) < opt.accumulator_threshold) continue;
    // A candidate: the pool changes below, the draws made ahead of this one are void.
    if (drawing) ahead->pause(), rng.discard(used), drawing = false;
    rho = n.dot(p1);  // the plane in the pool's frame
    ++sum.candidates;
    Plane pl;
    std::vector<std::uint32_t> rejected;
    planes::HullJob hull;
    planes::Verdict v = planes::grow_plane(pool, grid, i1, n, rho, opt.fit, cloud, pl, rejected, &hull);
    if (v != planes::Verdict::accepted) {
      ++sum.rejected[planes::verdict_name(v)];
      for (auto i : rejected) pool.spend(i);  // they keep their place in the pool, but stop voting
      ++rejections;
      if (centre_block) acc.clear_cell(cell);
      else acc.clear_far(key);
      continue;
    }
    pl.votes = opt.accumulator_threshold;
    for (auto i : pl.inliers) pool.remove(i);
    for (auto i : rejected) pool.spend(i);
    grid.maybe_compact(pool);
    hulls.add(out.size(), std::move(hull));
    out.push_back(std::move(pl));
    // Only the winning cell is emptied: the other cells keep their votes, so a storey's small
    // walls gather votes over the whole run instead of starting again after every plane (a
    // cell left over from a found plane's spread can only fire on a triple that fits it).
    if (centre_block) acc.clear_cell(cell);
    else acc.clear_far(key);
    since_plane = 0;
    rejections = 0;
  }
  ahead.reset();
  hulls.finish(out);
  sum.seconds = now_seconds() - t0;
  return planes::finish(std::move(out), std::move(sum), pool);
}

}  // namespace roomtrace
