#include "pipeline/preprocess/voxel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/core/error.hpp"
#include "pipeline/core/parallel.hpp"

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

Lattice lattice_of(const std::array<float, 3>& lo, const std::array<float, 3>& hi, double voxel) {
  Lattice L;
  L.inv = 1.0 / voxel;
  for (int k = 0; k < 3; ++k) {
    L.min[k] = lo[k];
    double cells = (static_cast<double>(hi[k]) - lo[k]) * L.inv;
    if (cells >= static_cast<double>(1ull << (21 + kBlockBits)))
      throw OptionError("voxel_size = " + std::to_string(voxel) + " m: the cloud spans " + std::to_string(static_cast<double>(hi[k]) - lo[k]) +
                        " m, too many voxels along one axis; use a larger voxel_size or crop the far outliers");
  }
  return L;
}

Lattice lattice_of(const PointCloud& c, double voxel) {
  const auto [lo, hi] = CloudPoints(c).bounds_local();
  return lattice_of(lo, hi, voxel);
}

// Ascending by the upper 32 bits, stable (LSD radix, 11 bits a pass; a pass whose digits are
// all 0 is skipped): the indices are unique, so the order std::sort gives (whose sort was
// 44 % of this stage's CPU on `large`).
void radix_sort_by_high_word(std::vector<std::uint64_t>& a) {
  std::vector<std::uint64_t> tmp(a.size());
  for (int shift = 32; shift < 64; shift += 11) {
    std::vector<std::size_t> count(2049, 0);
    for (const std::uint64_t x : a) ++count[((x >> shift) & 2047) + 1];
    if (count[1] == a.size()) continue;
    for (std::size_t d = 1; d < count.size(); ++d) count[d] += count[d - 1];
    for (const std::uint64_t x : a) tmp[count[(x >> shift) & 2047]++] = x;
    a.swap(tmp);
  }
}

}  // namespace

void VoxelOptions::check() const {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    throw OptionError("VoxelOptions.voxel_size = " + std::to_string(voxel_size) + ": must be a positive number of metres");
}

// Block (16^3 voxels, found through a cached map: consecutive points are near each other)
// -> a small open-addressing table of its occupied voxels, each entry holding the rank to
// beat beside its cell, so a point's test touches one cache line.
// The blocks are shared among the threads like a checkerboard ((bx + by + bz) mod threads):
// every thread reads every point and keeps the voxels of its own blocks, so a voxel's
// winner is the one point-order-free choice whatever the threads.
struct VoxelReducer::State {
  struct Entry {
    std::uint64_t rank;  // hash(seed, best): the one to beat
    std::uint32_t cell;  // cell in the block + 1; 0: empty
    std::uint32_t slot;
  };
  struct Part {
    BlockMap blocks;
    std::vector<std::vector<Entry>> tables;
    std::vector<std::uint32_t> filled;
    std::vector<std::uint64_t> best;  // per slot: the winning point's index
    std::vector<float> xyz;
    std::vector<int> scan;
  };
  Lattice L{};
  int nt = 1;
  std::uint64_t salt = 0;
  std::vector<Part> parts;
  bool empty = true;
};

VoxelReducer::VoxelReducer(const PointSource& src, const VoxelOptions& opt) : s_(std::make_unique<State>()) {
  opt.check();
  s_->empty = src.size() == 0;
  if (s_->empty) return;
  if (src.size() >= (1ull << 32))
    throw InputError(std::to_string(src.size()) + " points in one job: at most 4,294,967,295 (split the scans over several jobs)");
  const auto [lo, hi] = src.bounds_local();
  s_->L = lattice_of(lo, hi, opt.voxel_size);
  s_->nt = thread_count(0);
  s_->parts.resize(static_cast<std::size_t>(s_->nt));
  s_->salt = splitmix64(opt.random_seed);
}
VoxelReducer::~VoxelReducer() = default;

void VoxelReducer::add(const PointChunk& c) {
  if (s_->empty) return;
  const Lattice& L = s_->L;
  const int nt = s_->nt;
  const std::uint64_t salt = s_->salt;
  using Entry = State::Entry;
  auto slot_of = [](std::uint32_t cell) { return static_cast<std::size_t>(cell * 0x9e3779b97f4a7c15ull >> 40); };
  auto insert = [&](std::vector<Entry>& t, const Entry& e) {
    const std::size_t mask = t.size() - 1;
    std::size_t h = slot_of(e.cell) & mask;
    while (t[h].cell) h = (h + 1) & mask;
    t[h] = e;
  };
  // A block's owner without a division per point where the thread count allows (2, 4, ...);
  // block coordinates are below 2^21, so their sum fits 32 bits.
  const std::uint32_t nt32 = static_cast<std::uint32_t>(nt);
  const bool pow2 = (nt32 & (nt32 - 1)) == 0;
  parallel_for(s_->parts.size(), nt, [&](std::size_t me) {
    State::Part& P = s_->parts[me];
    // Points go by batches: first their blocks and cells, then the tables, each entry
    // fetched a few points ahead (a block's table is far from the last one's: the table
    // lookups were a cache miss each, a third of the pass).
    struct Todo {
      std::uint32_t j, b, cell;
    };
    constexpr std::size_t kBatch = 256, kAhead = 8;
    Todo todo[kBatch];
    std::int64_t v[3];
    for (std::size_t j0 = 0; j0 < c.n; j0 += kBatch) {
      std::size_t m = 0;
      for (std::size_t j = j0, je = std::min(c.n, j0 + kBatch); j < je; ++j) {
        L.voxel(c.xyz + 3 * j, v);
        if (nt > 1) {
          const std::uint32_t sum = static_cast<std::uint32_t>((v[0] >> kBlockBits) + (v[1] >> kBlockBits) + (v[2] >> kBlockBits));
          if ((pow2 ? sum & (nt32 - 1) : sum % nt32) != me) continue;
        }
        const std::uint32_t b = P.blocks.id(Lattice::block_key(v));
        if (b >= P.tables.size()) P.tables.emplace_back(16, Entry{0, 0, 0}), P.filled.push_back(0);
        const std::uint32_t cell = static_cast<std::uint32_t>((v[0] & (kBlock - 1)) | ((v[1] & (kBlock - 1)) << kBlockBits) |
                                                              ((v[2] & (kBlock - 1)) << (2 * kBlockBits))) + 1;
        todo[m++] = {static_cast<std::uint32_t>(j), b, cell};
      }
      for (std::size_t q = 0; q < m; ++q) {
        if (q + kAhead < m) {
          const std::vector<Entry>& ta = P.tables[todo[q + kAhead].b];
          __builtin_prefetch(&ta[slot_of(todo[q + kAhead].cell) & (ta.size() - 1)]);
        }
        const Todo& d = todo[q];
        std::vector<Entry>& t = P.tables[d.b];
        const std::size_t mask = t.size() - 1;
        std::size_t h = slot_of(d.cell) & mask;
        while (t[h].cell && t[h].cell != d.cell) h = (h + 1) & mask;
        const std::uint64_t i = c.first + d.j;
        const std::uint64_t r = splitmix64(salt ^ i);
        const float* p = c.xyz + 3 * d.j;
        if (t[h].cell) {
          if (r < t[h].rank) {
            const std::uint32_t s = t[h].slot;
            t[h].rank = r, P.best[s] = i, std::copy_n(p, 3, &P.xyz[3 * s]), P.scan[s] = c.scan;
          }
          continue;
        }
        const std::uint32_t s = static_cast<std::uint32_t>(P.best.size());
        P.best.push_back(i), P.xyz.insert(P.xyz.end(), p, p + 3), P.scan.push_back(c.scan);
        t[h] = {r, d.cell, s};
        if (2 * ++P.filled[d.b] > t.size()) {
          std::vector<Entry> g(2 * t.size(), Entry{0, 0, 0});
          for (const Entry& e : t)
            if (e.cell) insert(g, e);
          t.swap(g);
        }
      }
    }
  });
}

ReducedPoints VoxelReducer::finish(const Context& ctx) {
  ReducedPoints out;
  if (s_->empty) return out;
  std::vector<State::Part>& parts = s_->parts;
  // Every kept point in index order: each part's slots sorted, then merged. The sort keys are
  // (index << 32 | slot), one word each: sorting slots by an indirect index was a cache miss
  // per comparison. Indices stay below 2^32 (the constructor refuses larger sources).
  std::vector<std::vector<std::uint64_t>> order(parts.size());
  parallel_for(parts.size(), s_->nt, [&](std::size_t q) {
    State::Part& P = parts[q];
    std::vector<std::vector<State::Entry>>().swap(P.tables), P.blocks = BlockMap();
    order[q].resize(P.best.size());
    for (std::size_t s = 0; s < order[q].size(); ++s) order[q][s] = P.best[s] << 32 | s;
    radix_sort_by_high_word(order[q]);
  });
  std::size_t kept = 0;
  for (auto& o : order) kept += o.size();
  ctx.progress("preprocess.voxel", 50);
  out.index.reserve(kept), out.xyz.reserve(3 * kept), out.scan.reserve(kept);
  std::vector<std::size_t> head(parts.size(), 0);
  const std::size_t every = std::max<std::size_t>(1, kept / 10);
  for (std::size_t n = 0; n < kept; ++n) {
    if (n % every == every - 1) ctx.progress("preprocess.voxel", 50 + 50.0 * static_cast<double>(n) / static_cast<double>(kept));
    std::size_t q = parts.size();
    for (std::size_t r = 0; r < parts.size(); ++r)
      if (head[r] < order[r].size() && (q == parts.size() || order[r][head[r]] < order[q][head[q]])) q = r;
    const State::Part& P = parts[q];
    const std::uint64_t key = order[q][head[q]++];
    const std::uint32_t s = static_cast<std::uint32_t>(key);
    out.index.push_back(key >> 32);
    out.xyz.insert(out.xyz.end(), &P.xyz[3 * s], &P.xyz[3 * s] + 3);
    out.scan.push_back(P.scan[s]);
  }
  parts.clear();
  s_->empty = true;  // handed out: a second finish() gives nothing
  return out;
}

ReducedPoints voxel_reduce_stream(const PointSource& src, const VoxelOptions& opt, const Context& ctx) {
  VoxelReducer r(src, opt);
  if (src.size() == 0) return {};
  const double total = static_cast<double>(src.size());
  const std::size_t every = std::max<std::size_t>(1, src.size() / 50);  // progress 50 times
  src.for_each([&](const PointChunk& c) {
    ctx.check_cancel();
    for (std::size_t j = c.first % every ? every - c.first % every : 0; j < c.n; j += every)
      ctx.progress("preprocess.voxel", 100.0 * static_cast<double>(c.first + j) / total);
    r.add(c);
  });
  return r.finish();  // the pass is the stage's progress: the sort and merge are quick
}

PointCloud reduced_cloud(const PointSource& src, ReducedPoints r) {
  PointCloud c;
  c.set_offset(src.offset());
  c.xyz_mut() = std::move(r.xyz);
  if (!src.scan_starts().empty()) {
    Attribute& a = c.attribute("scan_id");
    for (std::size_t k = 0; k < r.scan.size(); ++k) a.data[k] = static_cast<float>(r.scan[k]);
  }
  return c;
}

std::vector<std::size_t> voxel_select(const PointCloud& c, const VoxelOptions& opt, const Context& ctx) {
  return voxel_reduce_stream(CloudPoints(c), opt, ctx).index;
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
  OccupancyGrid g = empty(voxel, lo, hi, max_bytes);
  for (std::size_t i = 0; i < c.size(); ++i) g.add(c.local(i));
  return g;
}

OccupancyGrid OccupancyGrid::empty(double voxel, const Vec3d& lo, const Vec3d& hi, std::uint64_t max_bytes) {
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
  if (!region_.empty()) g.summarise();
  return g;
}

void OccupancyGrid::summarise() {
  constexpr int R = kRegionBits - kCoarseBits;  // blocks to a region, log2
  rnx_ = (cnx_ + (1 << R) - 1) >> R, rny_ = (cny_ + (1 << R) - 1) >> R, rnz_ = (cnz_ + (1 << R) - 1) >> R;
  region_.assign((static_cast<std::uint64_t>(rnx_) * rny_ * rnz_ + 63) / 64, 0);
  for (std::int64_t bz = 0; bz < cnz_; ++bz)
    for (std::int64_t by = 0; by < cny_; ++by)
      for (std::int64_t bx = 0; bx < cnx_; ++bx)
        if (coarse(bx, by, bz)) {
          const std::uint64_t k = (static_cast<std::uint64_t>(bz >> R) * rny_ + (by >> R)) * rnx_ + (bx >> R);
          region_[k >> 6] |= 1ull << (k & 63);
        }
}

std::size_t OccupancyGrid::count() const {
  std::size_t n = 0;
  for (auto w : bits_) n += __builtin_popcountll(w);
  return n;
}

}  // namespace roomtrace
