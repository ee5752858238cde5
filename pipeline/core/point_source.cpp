#include "pipeline/core/point_source.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <unordered_map>
#include <numeric>
#include <exception>
#include <thread>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "pipeline/core/error.hpp"
#include "pipeline/core/parallel.hpp"

namespace roomtrace {

std::vector<float> PointSource::fetch(const std::vector<std::size_t>& idx) const {
  std::vector<std::size_t> order(idx.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return idx[a] < idx[b]; });
  std::vector<float> out(3 * idx.size());
  std::size_t k = 0;
  for_each([&](const PointChunk& c) {
    for (; k < order.size() && idx[order[k]] < c.first + c.n; ++k)
      std::copy_n(c.xyz + 3 * (idx[order[k]] - c.first), 3, &out[3 * order[k]]);
  });
  return out;
}

CloudPoints::CloudPoints(const PointCloud& c) : c_(c) {
  if (!c.scan_starts.empty()) starts_ = c.scan_starts;
  else if (const Attribute* s = c.find("scan_id")) {
    // Runs of one scan id; a scan seen in two runs gets two entries (scan_of goes by run).
    for (std::size_t i = 0; i < c.size(); ++i)
      if (i == 0 || s->data[i] != s->data[i - 1]) starts_.push_back(i);
  }
}

void CloudPoints::for_each(const std::function<void(const PointChunk&)>& f) const {
  const std::size_t n = c_.size();
  const Attribute* sid = c_.scan_starts.empty() ? c_.find("scan_id") : nullptr;
  for (std::size_t k = 0; k < std::max<std::size_t>(1, starts_.size()); ++k) {
    const std::size_t b = starts_.empty() ? 0 : starts_[k], e = k + 1 < starts_.size() ? starts_[k + 1] : n;
    const int scan = starts_.empty() ? -1 : sid ? static_cast<int>(sid->data[b]) : static_cast<int>(k);
    for (std::size_t i = b; i < e; i += SpilledPoints::kChunk)
      f(PointChunk{i, std::min(e - i, SpilledPoints::kChunk), scan, c_.local(i)});
  }
}

std::pair<std::array<float, 3>, std::array<float, 3>> CloudPoints::bounds_local() const {
  std::array<float, 3> lo{0, 0, 0}, hi{0, 0, 0};
  if (c_.empty()) return {lo, hi};
  const auto [a, b] = c_.bounds();
  for (int k = 0; k < 3; ++k) lo[k] = static_cast<float>(a[k] - c_.offset()[k]), hi[k] = static_cast<float>(b[k] - c_.offset()[k]);
  return {lo, hi};
}

SpilledPoints::SpilledPoints(const std::string& path, const Vec3d& offset) : path_(path), offset_(offset) {
  f_ = std::fopen(path.c_str(), "wb");
  if (!f_) throw InputError(path + ": cannot create the points' spill file: " + std::strerror(errno));
}

SpilledPoints::~SpilledPoints() {
  if (f_) std::fclose(f_);
  ::unlink(path_.c_str());
}

void rebase_points(const float* xyz, std::size_t n, const Vec3d& from, const Vec3d& to, float* out) {
  const double d[3] = {from[0] - to[0], from[1] - to[1], from[2] - to[2]};
  if (d[0] == 0 && d[1] == 0 && d[2] == 0) {
    std::memcpy(out, xyz, 12 * n);
    return;
  }
  for (std::size_t i = 0; i < 3 * n; ++i) out[i] = static_cast<float>(xyz[i] + d[i % 3]);
}

void SpilledPoints::add_scan(const float* xyz, std::size_t n) {
  begin_scan();
  append(xyz, n);
}

void SpilledPoints::append(const float* xyz, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) {
      const float v = xyz[3 * i + k];
      if (n_ == 0 && i == 0) lo_[k] = hi_[k] = v;
      lo_[k] = std::min(lo_[k], v), hi_[k] = std::max(hi_[k], v);
    }
  if (n && std::fwrite(xyz, 12, n, f_) != n) throw InputError(path_ + ": cannot write the points' spill file (disk full?): " + std::strerror(errno));
  n_ += n;
}

void SpilledPoints::finish() {
  if (f_ && std::fclose(f_) != 0) {
    f_ = nullptr;
    throw InputError(path_ + ": cannot write the points' spill file (disk full?)");
  }
  f_ = nullptr;
}

void SpilledPoints::set_rotation(const std::array<std::array<double, 3>, 3>& R) {
  R_ = R, rotated_ = true, bounds_stale_ = true;
}

void SpilledPoints::for_each(const std::function<void(const PointChunk&)>& f) const {
  // The chunks in order (none spans two scans).
  struct Part {
    std::size_t first, n;
    int scan;
  };
  std::vector<Part> parts;
  for (std::size_t k = 0, i = 0; k < starts_.size(); ++k)
    for (const std::size_t e = k + 1 < starts_.size() ? starts_[k + 1] : n_; i < e; i += std::min(e - i, kChunk))
      parts.push_back({i, std::min(e - i, kChunk), static_cast<int>(k)});
  // Unrotated points are handed out where they lie in the page cache, mapped: no copy into a
  // buffer (the kernel's copy of 345 MB a pass on `large`, five passes), no reading thread.
  // Each chunk's pages leave this process's mapping once f is done with it (the page cache
  // keeps them for the next pass): the resident set stays one chunk, not the file.
  // Only once the file is complete: a mapping read past its end would be a SIGBUS, not an error.
  if (!rotated_ && n_ > 0 && !f_) {
    const std::size_t bytes = 12 * n_;
    void* map = MAP_FAILED;
    if (const int fd = ::open(path_.c_str(), O_RDONLY); fd >= 0) {
      struct stat st {};
      if (::fstat(fd, &st) != 0 || static_cast<std::size_t>(st.st_size) < bytes) {
        ::close(fd);
        throw InputError(path_ + ": the points' spill file is shorter than written");
      }
      map = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
      ::close(fd);
    }
    if (map == MAP_FAILED) throw InputError(path_ + ": cannot map the points' spill file: " + std::strerror(errno));
    struct Unmap {
      void* m;
      std::size_t n;
      ~Unmap() { ::munmap(m, n); }
    } unmap{map, bytes};
    const float* all = static_cast<const float*>(map);
    const std::size_t page = static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
    char* base = static_cast<char*>(map);
    for (std::size_t q = 0; q < parts.size(); ++q) {
      if (q + 1 < parts.size()) ::madvise(base + 12 * parts[q + 1].first / page * page, 12 * parts[q + 1].n, MADV_WILLNEED);
      f(PointChunk{parts[q].first, parts[q].n, parts[q].scan, all + 3 * parts[q].first});
      const std::size_t a = (12 * parts[q].first + page - 1) / page * page, b = 12 * (parts[q].first + parts[q].n) / page * page;
      if (b > a) ::madvise(base + a, b - a, MADV_DONTNEED);
    }
    return;
  }
  std::FILE* in = std::fopen(path_.c_str(), "rb");
  if (!in) throw InputError(path_ + ": cannot reopen the points' spill file: " + std::strerror(errno));
  auto load = [&](const Part& p, float* buf) {
    if (std::fread(buf, 12, p.n, in) != p.n) throw InputError(path_ + ": the points' spill file is shorter than written");
    if (rotated_) rotate_points(R_, buf, p.n);
  };
  // The next chunk is read (and rotated) on a thread of its own while f works on this one:
  // two chunk buffers held instead of one.
  std::size_t most = 0;
  for (const Part& p : parts) most = std::max(most, p.n);
  std::vector<float> buf[2];
  for (auto& b : buf) b.resize(3 * most);  // once each: a grown buffer would leave its old block behind
  std::thread next;
  std::exception_ptr read_error;
  try {
    if (!parts.empty()) load(parts[0], buf[0].data());
    for (std::size_t q = 0; q < parts.size(); ++q) {
      float* cur = buf[q & 1].data();
      if (q + 1 < parts.size()) {
        next = std::thread([&, q, nb = buf[(q + 1) & 1].data()] {
          try {
            load(parts[q + 1], nb);
          } catch (...) {
            read_error = std::current_exception();
          }
        });
      }
      f(PointChunk{parts[q].first, parts[q].n, parts[q].scan, cur});
      if (next.joinable()) next.join();
      if (read_error) std::rethrow_exception(read_error);
    }
  } catch (...) {
    if (next.joinable()) next.join();
    std::fclose(in);
    throw;
  }
  std::fclose(in);
}

std::vector<float> SpilledPoints::fetch(const std::vector<std::size_t>& idx) const {
  if (f_ || idx.size() * 64 > n_) return PointSource::fetch(idx);  // still being written, or most of the file
  const int fd = ::open(path_.c_str(), O_RDONLY);
  if (fd < 0) throw InputError(path_ + ": cannot reopen the points' spill file: " + std::strerror(errno));
  // In file order: the reads go forward through it.
  std::vector<std::size_t> order(idx.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return idx[a] < idx[b]; });
  std::vector<float> out(3 * idx.size());
  for (std::size_t k : order) {
    float* q = &out[3 * k];
    if (idx[k] >= n_ || ::pread(fd, q, 12, static_cast<off_t>(12 * idx[k])) != 12) {
      ::close(fd);
      throw InputError(path_ + ": the points' spill file is shorter than written");
    }
    if (rotated_) rotate_points(R_, q, 1);
  }
  ::close(fd);
  return out;
}

std::pair<std::array<float, 3>, std::array<float, 3>> bounds_by_pass(const PointSource& src) {
  std::array<float, 3> lo{}, hi{};
  bool first = true;
  src.for_each([&](const PointChunk& c) {
    for (std::size_t j = 0; j < c.n; ++j) {
      if (first) lo = hi = {c.xyz[3 * j], c.xyz[3 * j + 1], c.xyz[3 * j + 2]}, first = false;
      for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], c.xyz[3 * j + k]), hi[k] = std::max(hi[k], c.xyz[3 * j + k]);
    }
  });
  return {lo, hi};
}

std::pair<std::array<float, 3>, std::array<float, 3>> SpilledPoints::bounds_local() const {
  if (bounds_stale_) {
    // Leveled: the rotated points' bounds, one more pass (inputs that are not z-up only).
    const auto b = bounds_by_pass(*this);
    const_cast<std::array<float, 3>&>(lo_) = b.first, const_cast<std::array<float, 3>&>(hi_) = b.second;
    bounds_stale_ = false;
  }
  return {lo_, hi_};
}

void for_each_near(const PointSource& src, const std::vector<float>& seeds, double cell,
                   const std::function<void(std::uint32_t, const float*)>& f, const std::function<void(const PointChunk&)>& also) {
  const double inv = 1 / cell;
  auto key = [&](const float* p, int dx, int dy, int dz) {
    auto c = [&](float v, int d) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(v * inv)) + d + (1 << 20)) & 0x1fffff; };
    return (c(p[0], dx) << 42) | (c(p[1], dy) << 21) | c(p[2], dz);
  };
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> want;
  std::vector<std::uint64_t> filter(1 << 18, 0);  // 2^24 bits
  auto bit = [](std::uint64_t k) { return (k * 0x9e3779b97f4a7c15ull) >> 40; };
  for (std::uint32_t s = 0; 3 * static_cast<std::size_t>(s) < seeds.size(); ++s)
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const std::uint64_t k = key(&seeds[3 * s], dx, dy, dz);
          want[k].push_back(s);
          filter[bit(k) >> 6] |= 1ull << (bit(k) & 63);
        }
  // The cells flat, open addressing (the point lookups were a std::unordered_map's node
  // chase each, a sixth of the points on a dense scan): slot -> key, its seeds in
  // seeds_of[first[slot], first[slot + 1]), in the order they were listed.
  constexpr std::uint64_t kEmpty = ~0ull;  // no key: its fields are 21 bits
  int bits = 10;
  while ((std::size_t{1} << bits) < 2 * want.size()) ++bits;
  const std::size_t slots = std::size_t{1} << bits, mask = slots - 1;
  // The product's top bits: they depend on every bit of the key (its low bits would not see x).
  auto home = [&](std::uint64_t k) { return static_cast<std::size_t>((k * 0x9e3779b97f4a7c15ull) >> (64 - bits)); };
  std::vector<std::uint64_t> keys(slots, kEmpty);
  std::vector<std::uint32_t> count(slots + 1, 0), first(slots + 1, 0), seeds_of;
  for (const auto& [k, list] : want) {
    std::size_t h = home(k);
    while (keys[h] != kEmpty) h = (h + 1) & mask;
    keys[h] = k, count[h] = static_cast<std::uint32_t>(list.size());
  }
  for (std::size_t h = 0; h < slots; ++h) first[h + 1] = first[h] + count[h];
  seeds_of.resize(first[slots]);
  for (const auto& [k, list] : want) {
    std::size_t h = home(k);
    while (keys[h] != k) h = (h + 1) & mask;
    std::copy(list.begin(), list.end(), seeds_of.begin() + first[h]);
  }
  want.clear();
  // Each chunk's points are looked up on every core, in parts; f then sees the hits in
  // point order on this thread (sums come out the same whatever the threads).
  const int nt = thread_count(0);
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> hits(static_cast<std::size_t>(nt));  // (point, slot)
  src.for_each([&](const PointChunk& c) {
    const std::size_t per = (c.n + nt - 1) / nt;
    parallel_for(hits.size(), nt, [&](std::size_t t) {
      hits[t].clear();
      for (std::size_t j = t * per, e = std::min(c.n, (t + 1) * per); j < e; ++j) {
        const std::uint64_t k = key(c.xyz + 3 * j, 0, 0, 0);
        if (!((filter[bit(k) >> 6] >> (bit(k) & 63)) & 1)) continue;
        std::size_t h = home(k);
        while (keys[h] != kEmpty && keys[h] != k) h = (h + 1) & mask;
        if (keys[h] == k) hits[t].push_back({static_cast<std::uint32_t>(j), static_cast<std::uint32_t>(h)});
      }
    });
    for (const auto& hs : hits)
      for (const auto& [j, h] : hs)
        for (std::uint32_t q = first[h]; q < first[h + 1]; ++q) f(seeds_of[q], c.xyz + 3 * j);
    if (also) also(c);
  });
}

}  // namespace roomtrace
