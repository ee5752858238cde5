#include "pipeline/preprocess/voxel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/core/error.hpp"

namespace roomtrace {
namespace {

inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Open-addressing map block key → dense block id, with a one-entry cache: scan order is
// spatially coherent, so most lookups hit the previous block.
class BlockMap {
 public:
  std::uint32_t id(std::uint64_t key) {
    if (key == last_key_) return last_id_;
    if (2 * (size_ + 1) > keys_.size()) grow();
    std::size_t mask = keys_.size() - 1, h = splitmix64(key) & mask;
    while (keys_[h] != kEmpty && keys_[h] != key) h = (h + 1) & mask;
    if (keys_[h] == kEmpty) {
      keys_[h] = key;
      ids_[h] = static_cast<std::uint32_t>(size_++);
    }
    last_key_ = key;
    return last_id_ = ids_[h];
  }
  std::size_t size() const { return size_; }
  void reset_cache() { last_key_ = kEmpty; }

 private:
  static constexpr std::uint64_t kEmpty = ~0ull;
  void grow() {
    std::vector<std::uint64_t> k(std::max<std::size_t>(1024, keys_.size() * 2), kEmpty);
    std::vector<std::uint32_t> v(k.size());
    std::size_t mask = k.size() - 1;
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      if (keys_[i] == kEmpty) continue;
      std::size_t h = splitmix64(keys_[i]) & mask;
      while (k[h] != kEmpty) h = (h + 1) & mask;
      k[h] = keys_[i];
      v[h] = ids_[i];
    }
    keys_.swap(k);
    ids_.swap(v);
    last_key_ = kEmpty;
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> ids_;
  std::size_t size_ = 0;
  std::uint64_t last_key_ = kEmpty;
  std::uint32_t last_id_ = 0;
};

constexpr int kBlockBits = 4;  // blocks of 16^3 voxels
constexpr int kBlock = 1 << kBlockBits;

struct Lattice {
  float min[3];
  double inv;
  void voxel(const float* p, std::int64_t v[3]) const {
    for (int k = 0; k < 3; ++k) v[k] = static_cast<std::int64_t>((p[k] - min[k]) * inv);
  }
  static std::uint64_t block_key(const std::int64_t v[3]) {
    return (static_cast<std::uint64_t>(v[0] >> kBlockBits) << 42) |
           (static_cast<std::uint64_t>(v[1] >> kBlockBits) << 21) | static_cast<std::uint64_t>(v[2] >> kBlockBits);
  }
};

Lattice lattice_of(const PointCloud& c, double voxel) {
  Lattice L;
  auto [lo, hi] = c.bounds();
  const auto& o = c.offset();
  L.inv = 1.0 / voxel;
  for (int k = 0; k < 3; ++k) {
    L.min[k] = static_cast<float>(lo[k] - o[k]);
    double cells = (hi[k] - lo[k]) * L.inv;
    if (cells >= static_cast<double>(1ull << (21 + kBlockBits)))
      throw OptionError("voxel_size = " + std::to_string(voxel) + " m: the cloud spans " + std::to_string(hi[k] - lo[k]) +
                        " m, too many voxels along one axis; use a larger voxel_size or crop the far outliers");
  }
  return L;
}

}  // namespace

void VoxelOptions::check() const {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    throw OptionError("VoxelOptions.voxel_size = " + std::to_string(voxel_size) + ": must be a positive number of metres");
}

std::vector<std::size_t> voxel_select(const PointCloud& c, const VoxelOptions& opt, const Context& ctx) {
  opt.check();
  const std::size_t n = c.size();
  if (n == 0) return {};
  const Lattice L = lattice_of(c, opt.voxel_size);
  BlockMap blocks;
  std::vector<std::uint32_t> count;
  std::int64_t v[3];
  // Three passes over the points: a third of the stage each, reported every 2^20 points.
  auto report = [&](int pass, std::size_t i) {
    ctx.check_cancel();
    ctx.progress("preprocess.voxel", (pass + static_cast<double>(i) / static_cast<double>(n)) * 100.0 / 3);
  };
  for (std::size_t i = 0; i < n; ++i) {  // pass 1: count points per block
    if ((i & 0xfffff) == 0) report(0, i);
    L.voxel(c.local(i), v);
    std::uint32_t b = blocks.id(Lattice::block_key(v));
    if (b >= count.size()) count.push_back(0);
    ++count[b];
  }
  std::vector<std::uint64_t> start(count.size() + 1, 0);
  for (std::size_t b = 0; b < count.size(); ++b) start[b + 1] = start[b] + count[b];
  std::vector<std::uint32_t> order(n);  // pass 2: point indices grouped by block
  {
    std::vector<std::uint64_t> fill(start.begin(), start.end() - 1);
    blocks.reset_cache();
    for (std::size_t i = 0; i < n; ++i) {
      if ((i & 0xfffff) == 0) report(1, i);
      L.voxel(c.local(i), v);
      order[fill[blocks.id(Lattice::block_key(v))]++] = static_cast<std::uint32_t>(i);
    }
  }
  // pass 3: per block, the point with the smallest hash(seed, index) wins its voxel — a
  // uniform random pick that does not depend on the order of the points.
  std::vector<std::uint64_t> keep((n + 63) / 64, 0);
  std::vector<std::uint64_t> best(kBlock * kBlock * kBlock, ~0ull);
  std::vector<std::uint32_t> best_i(best.size());
  std::vector<std::uint16_t> touched;
  touched.reserve(best.size());
  const std::uint64_t salt = splitmix64(opt.random_seed);
  for (std::size_t b = 0; b + 1 < start.size(); ++b) {
    if (((start[b + 1] ^ start[b]) >> 20) != 0) report(2, start[b]);  // a 2^20 boundary passed
    for (std::uint64_t k = start[b]; k < start[b + 1]; ++k) {
      const std::uint32_t i = order[k];
      L.voxel(c.local(i), v);
      const std::uint16_t cell = static_cast<std::uint16_t>((v[0] & (kBlock - 1)) | ((v[1] & (kBlock - 1)) << kBlockBits) |
                                                            ((v[2] & (kBlock - 1)) << (2 * kBlockBits)));
      const std::uint64_t pri = splitmix64(salt ^ i);
      if (best[cell] == ~0ull) touched.push_back(cell);
      if (pri < best[cell]) best[cell] = pri, best_i[cell] = i;
    }
    for (std::uint16_t cell : touched) {
      keep[best_i[cell] >> 6] |= 1ull << (best_i[cell] & 63);
      best[cell] = ~0ull;
    }
    touched.clear();
  }
  std::vector<std::size_t> out;
  for (std::size_t w = 0; w < keep.size(); ++w)
    for (std::uint64_t bits = keep[w]; bits; bits &= bits - 1) out.push_back(w * 64 + __builtin_ctzll(bits));
  return out;
}

PointCloud voxel_reduce(const PointCloud& c, const VoxelOptions& opt, const Context& ctx) {
  PointCloud out = c.subset(voxel_select(c, opt, ctx));
  if (opt.pick == VoxelOptions::Pick::centre && !out.empty()) {
    const Lattice L = lattice_of(c, opt.voxel_size);
    std::int64_t v[3];
    for (std::size_t i = 0; i < out.size(); ++i) {
      float* p = out.local_mut(i);
      L.voxel(p, v);
      for (int k = 0; k < 3; ++k) p[k] = static_cast<float>(L.min[k] + (v[k] + 0.5) * opt.voxel_size);
    }
  }
  return out;
}

OccupancyGrid OccupancyGrid::build(const PointCloud& c, double voxel, std::uint64_t max_bytes) {
  auto [lo, hi] = c.bounds();
  const auto& o = c.offset();
  for (int k = 0; k < 3; ++k) lo[k] -= o[k], hi[k] -= o[k];
  return build(c, voxel, lo, hi, max_bytes);
}

OccupancyGrid OccupancyGrid::build(const PointCloud& c, double voxel, const Vec3d& lo, const Vec3d& hi, std::uint64_t max_bytes) {
  if (!(voxel > 0)) throw OptionError("voxel_size = " + std::to_string(voxel) + ": must be positive");
  OccupancyGrid g;
  g.voxel_ = voxel;
  g.inv_ = 1.0 / voxel;
  std::int64_t dims[3];
  for (int k = 0; k < 3; ++k) {
    g.min_[k] = lo[k] - voxel;
    dims[k] = static_cast<std::int64_t>(std::ceil(std::max(0.0, hi[k] - lo[k]) / voxel)) + 3;
  }
  const double bytes = static_cast<double>(dims[0]) * dims[1] * dims[2] / 8.0;
  if (bytes > static_cast<double>(max_bytes))
    throw OptionError("occupancy grid of " + std::to_string(dims[0]) + " x " + std::to_string(dims[1]) + " x " +
                      std::to_string(dims[2]) + " voxels needs " + std::to_string(static_cast<long long>(bytes / 1048576)) +
                      " MiB, more than the limit of " + std::to_string(max_bytes / 1048576) +
                      " MiB; raise the occupancy voxel size or the memory limit");
  g.nx_ = dims[0], g.ny_ = dims[1], g.nz_ = dims[2];
  g.bits_.assign((static_cast<std::uint64_t>(g.nx_) * g.ny_ * g.nz_ + 63) / 64, 0);
  g.cnx_ = (g.nx_ + kCoarse - 1) >> kCoarseBits, g.cny_ = (g.ny_ + kCoarse - 1) >> kCoarseBits, g.cnz_ = (g.nz_ + kCoarse - 1) >> kCoarseBits;
  g.coarse_.assign((static_cast<std::uint64_t>(g.cnx_) * g.cny_ * g.cnz_ + 63) / 64, 0);
  for (std::size_t i = 0; i < c.size(); ++i) {
    const float* p = c.local(i);
    const std::int64_t ix = g.index(p[0], 0), iy = g.index(p[1], 1), iz = g.index(p[2], 2);
    if (ix < 0 || iy < 0 || iz < 0 || ix >= g.nx_ || iy >= g.ny_ || iz >= g.nz_) continue;
    std::uint64_t k = (static_cast<std::uint64_t>(iz) * g.ny_ + iy) * g.nx_ + ix;
    g.bits_[k >> 6] |= 1ull << (k & 63);
    k = (static_cast<std::uint64_t>(iz >> kCoarseBits) * g.cny_ + (iy >> kCoarseBits)) * g.cnx_ + (ix >> kCoarseBits);
    g.coarse_[k >> 6] |= 1ull << (k & 63);
  }
  return g;
}

namespace {
// out |= in shifted by k bits (k > 0: towards higher indices) over the flat bit index.
void or_shifted(const std::vector<std::uint64_t>& in, std::vector<std::uint64_t>& out, std::int64_t k) {
  const std::int64_t n = static_cast<std::int64_t>(in.size()), q = (k >= 0 ? k : -k) / 64;
  const int r = static_cast<int>((k >= 0 ? k : -k) % 64);
  for (std::int64_t w = 0; w < n; ++w) {
    std::uint64_t v = 0;
    if (k >= 0) {
      const std::int64_t a = w - q, b = a - 1;
      if (a >= 0) v |= in[a] << r;
      if (r && b >= 0) v |= in[b] >> (64 - r);
    } else {
      const std::int64_t a = w + q, b = a + 1;
      if (a < n) v |= in[a] >> r;
      if (r && b < n) v |= in[b] << (64 - r);
    }
    out[w] |= v;
  }
}
std::vector<std::uint64_t> grow6(const std::vector<std::uint64_t>& in, std::int64_t nx, std::int64_t ny) {
  // Along x the shift also carries a bit across a row's end into the next row's first voxel:
  // grids are padded by a voxel, so that voxel is never a ray's.
  std::vector<std::uint64_t> out = in;
  for (std::int64_t k : {std::int64_t{1}, nx, nx * ny}) or_shifted(in, out, k), or_shifted(in, out, -k);
  return out;
}
}  // namespace

OccupancyGrid OccupancyGrid::dilated() const {
  OccupancyGrid g = *this;
  g.bits_ = grow6(bits_, nx_, ny_);
  g.coarse_ = grow6(coarse_, cnx_, cny_);  // a grown voxel may cross into the next block
  return g;
}

std::size_t OccupancyGrid::count() const {
  std::size_t n = 0;
  for (auto w : bits_) n += __builtin_popcountll(w);
  return n;
}

}  // namespace roomtrace
