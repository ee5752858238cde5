#include "pipeline/job/replayed_points.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "pipeline/core/error.hpp"

namespace roomtrace {

namespace {
// Fletcher-like over 64-bit words (b weighs each word by its place): a changed or moved
// coordinate changes it. A sum per word, no multiply: a few % of a pass's parsing.
std::uint64_t checksum(const std::vector<float>& xyz) {
  std::uint64_t a = 0, b = 0;
  const char* p = reinterpret_cast<const char*>(xyz.data());
  for (std::size_t i = 0; i < xyz.size() / 2; ++i) {
    std::uint64_t w;
    std::memcpy(&w, p + 8 * i, 8);
    a += w, b += a;
  }
  if (xyz.size() % 2) {
    std::uint32_t w;
    std::memcpy(&w, &xyz.back(), 4);
    a += w, b += a;
  }
  return a ^ (b * 0x9e3779b97f4a7c15ull);
}

[[noreturn]] void changed(const std::string& file, const std::string& what) {
  throw InputError(file + ": changed since the job first read it (" + what +
                   "); a job re-reads its binary scans at each pass: leave them unchanged until it ends");
}
}  // namespace

ReplayedPoints::Seen ReplayedPoints::take(io::Scan& s) const {
  Seen r;
  r.file = s.file;
  struct stat st {};
  if (::stat(s.file.c_str(), &st) != 0) changed(s.file, "it is gone");
  r.dev = st.st_dev, r.ino = st.st_ino, r.size = static_cast<std::uint64_t>(st.st_size);
  r.mtime_ns = static_cast<std::int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  r.ctime_ns = static_cast<std::int64_t>(st.st_ctim.tv_sec) * 1000000000 + st.st_ctim.tv_nsec;
  r.n = s.cloud.size();
  r.offset = s.cloud.offset();
  // Re-based to the first scan's offset exactly as spill_inputs does.
  const Vec3d& base = have_offset_ ? offset_ : r.offset;
  const double d[3] = {r.offset[0] - base[0], r.offset[1] - base[1], r.offset[2] - base[2]};
  std::vector<float>& xyz = s.cloud.xyz_mut();
  if (d[0] != 0 || d[1] != 0 || d[2] != 0)
    for (std::size_t i = 0; i < xyz.size(); ++i) xyz[i] = static_cast<float>(xyz[i] + d[i % 3]);
  r.sum = checksum(xyz);
  return r;
}

ReplayedPoints::ReplayedPoints(Reader read, const Context& ctx, const std::function<void(const io::Scan&)>& seen) : read_(std::move(read)) {
  read_(ctx, [&](io::Scan&& s) {
    if (seen) seen(s);
    Seen k = take(s);
    if (!have_offset_) offset_ = k.offset, have_offset_ = true;
    starts_.push_back(n_);
    const std::vector<float>& xyz = s.cloud.xyz();
    for (std::size_t i = 0; i < k.n; ++i)  // as SpilledPoints::add_scan
      for (int c = 0; c < 3; ++c) {
        const float v = xyz[3 * i + c];
        if (n_ == 0 && i == 0) lo_[c] = hi_[c] = v;
        lo_[c] = std::min(lo_[c], v), hi_[c] = std::max(hi_[c], v);
      }
    n_ += k.n;
    scans_.push_back(std::move(k));
    s.cloud = PointCloud();
  });
}

void ReplayedPoints::set_rotation(const std::array<std::array<double, 3>, 3>& R) {
  R_ = R, rotated_ = true, bounds_stale_ = true;
}

void ReplayedPoints::for_each(const std::function<void(const PointChunk&)>& f) const {
  std::size_t k = 0;
  read_(Context{}, [&](io::Scan&& s) {
    if (k >= scans_.size()) changed(s.file, "more scans than the " + std::to_string(scans_.size()) + " first read");
    const Seen& was = scans_[k];
    if (s.file != was.file) changed(was.file, "scan " + std::to_string(k) + " now comes from " + s.file);
    const Seen now = take(s);
    if (now.dev != was.dev || now.ino != was.ino) changed(was.file, "replaced by another file");
    if (now.size != was.size) changed(was.file, std::to_string(was.size) + " bytes then, " + std::to_string(now.size) + " now");
    if (now.mtime_ns != was.mtime_ns || now.ctime_ns != was.ctime_ns) changed(was.file, "written since");
    if (now.n != was.n) changed(was.file, std::to_string(was.n) + " points then, " + std::to_string(now.n) + " now");
    if (now.offset != was.offset || now.sum != was.sum) changed(was.file, "its points differ");
    std::vector<float>& xyz = s.cloud.xyz_mut();
    for (std::size_t i = 0; i < now.n; i += SpilledPoints::kChunk) {
      const std::size_t m = std::min(now.n - i, SpilledPoints::kChunk);
      float* p = xyz.data() + 3 * i;
      if (rotated_) rotate_points(R_, p, m);
      f(PointChunk{starts_[k] + i, m, static_cast<int>(k), p});
    }
    s.cloud = PointCloud();  // one scan held, not the file's
    ++k;
  });
  if (k != scans_.size()) changed(scans_[k].file, std::to_string(k) + " scans read, " + std::to_string(scans_.size()) + " the first time");
}

std::pair<std::array<float, 3>, std::array<float, 3>> ReplayedPoints::bounds_local() const {
  if (bounds_stale_) {  // as SpilledPoints: the rotated points' bounds, one more pass
    const auto b = bounds_by_pass(*this);
    const_cast<std::array<float, 3>&>(lo_) = b.first, const_cast<std::array<float, 3>&>(hi_) = b.second;
    bounds_stale_ = false;
  }
  return {lo_, hi_};
}

namespace {
// The header's first 64 KiB, or what there is.
std::string head_of(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::string h(64 << 10, '\0');
  f.read(h.data(), static_cast<std::streamsize>(h.size()));
  h.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, f.gcount())));
  return h;
}
bool replays_fast(const std::string& path, std::string format) {
  if (format.empty()) format = io::detect_format(path);
  for (auto& c : format) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (format == "las") return true;
  const std::string h = head_of(path);
  const auto end = h.find(format == "ply" ? "end_header" : "\nDATA ");
  if (end == std::string::npos) return false;  // the reader will say what is wrong
  if (format == "ply") return h.find("\nformat binary_") < end;
  if (format == "pcd") {
    const std::string data = h.substr(end + 6, 7);
    return data == "binary\n" || data == "binary\r";  // not ascii, not binary_compressed
  }
  return false;
}
}  // namespace

bool inputs_replay_fast(const std::vector<std::string>& files, const io::Manifest* manifest, const std::string& format) {
  std::size_t n = 0;
  if (manifest)
    for (const io::ScanEntry& e : manifest->scans) {
      if (!replays_fast(e.file, e.format)) return false;
      ++n;
    }
  for (const std::string& f : files) {
    if (!replays_fast(f, format)) return false;
    ++n;
  }
  return n > 0;
}

}  // namespace roomtrace
