#include "pipeline/job/replayed_points.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <thread>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "pipeline/core/error.hpp"

namespace roomtrace {

namespace {
// Fletcher-like over the scan's floats taken as 64-bit words in order (b weighs each word by
// its place), fed window by window: a changed or moved coordinate changes it. A sum per
// word, no multiply: a few % of a pass's parsing.
struct Checksum {
  std::uint64_t a = 0, b = 0;
  bool half = false;  // a float waits for its word's upper half
  std::uint32_t low = 0;
  void word(std::uint64_t w) { a += w, b += a; }
  void add(const float* p, std::size_t floats) {
    std::size_t i = 0;
    if (half && floats) {
      std::uint32_t hi;
      std::memcpy(&hi, p, 4);
      word(low | (static_cast<std::uint64_t>(hi) << 32)), half = false, i = 1;
    }
    for (; i + 1 < floats; i += 2) {
      std::uint64_t w;
      std::memcpy(&w, p + i, 8);
      word(w);
    }
    if (i < floats) std::memcpy(&low, p + i, 4), half = true;
  }
  std::uint64_t value() const {
    std::uint64_t A = a, B = b;
    if (half) A += low, B += A;
    return A ^ (B * 0x9e3779b97f4a7c15ull);
  }
};

[[noreturn]] void changed(const std::string& file, const std::string& what) {
  throw InputError(file + ": changed since the job first read it (" + what +
                   "); a job re-reads its binary scans at each pass: leave them unchanged until it ends");
}

struct Stopped {};  // the consumer of a pass gave up: the reading thread unwinds
}  // namespace

void ReplayedPoints::pass(const Context& ctx, Recorded* rec, const std::function<float*()>& take_buffer, const std::function<void(const PointChunk&)>& emit,
                          const std::function<void(const io::Scan&)>& seen) const {
  const bool first = rec != nullptr;
  const std::vector<std::size_t>& starts = first ? rec->starts : starts_;
  const std::vector<Seen>& scans = first ? rec->scans : scans_;
  const Vec3d& base = first ? rec->offset : offset_;
  std::size_t k = 0;      // the scan being read
  Seen now;               // its identity, this pass
  Checksum sum;
  bool opened = false, have_at = false;
  float* buf = nullptr;   // the chunk being filled
  std::size_t fill = 0, done = 0;  // points in buf; of this scan handed on
  auto hand_on = [&] {
    if (!fill) return;
    emit(PointChunk{starts[k] + done, fill, static_cast<int>(k), buf});
    done += fill, fill = 0, buf = nullptr;
  };
  Hooks hooks;
  hooks.open = [&](const std::string& file) {
    now = Seen{};
    now.file = file;
    struct stat st {};
    if (::stat(file.c_str(), &st) != 0) changed(file, "it is gone");
    now.dev = st.st_dev, now.ino = st.st_ino, now.size = static_cast<std::uint64_t>(st.st_size);
    now.mtime_ns = static_cast<std::int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
    if (first) {
      rec->starts.push_back(rec->n);
    } else {
      if (k >= scans.size()) changed(file, "more scans than the " + std::to_string(scans.size()) + " first read");
      const Seen& was = scans[k];
      if (file != was.file) changed(was.file, "scan " + std::to_string(k) + " now comes from " + file);
      if (now.dev != was.dev || now.ino != was.ino) changed(was.file, "replaced by another file");
      if (now.size != was.size) changed(was.file, std::to_string(was.size) + " bytes then, " + std::to_string(now.size) + " now");
      // Not the change time: a daemon job's input is a hard link to its upload, and linking
      // the upload into the next job (or unlinking an old one) changes it, not the points.
      if (now.mtime_ns != was.mtime_ns) changed(was.file, "written since");
    }
    sum = Checksum{}, opened = true, have_at = false, fill = 0, done = 0;
  };
  hooks.points = [&](const float* xyz, std::size_t n, const Vec3d& at) {
    if (!have_at) {
      now.offset = at, have_at = true;
      if (first && !rec->have_offset) rec->offset = at, rec->have_offset = true;
      if (!first && at != scans[k].offset) changed(now.file, "its points differ");
    }
    // More points than the first read found: refused before they go (they would have indices
    // of the next scan).
    if (!first && done + fill + n > scans[k].n) changed(now.file, "more than the " + std::to_string(scans[k].n) + " points first read");
    while (n) {
      if (!buf) buf = take_buffer();
      const std::size_t m = std::min(n, SpilledPoints::kChunk - fill);
      float* o = buf + 3 * fill;
      rebase_points(xyz, m, at, base, o);  // as spill_inputs does
      sum.add(o, 3 * m);
      xyz += 3 * m, n -= m, fill += m;
      if (fill == SpilledPoints::kChunk) hand_on();
    }
  };
  read_(ctx, hooks, [&](io::Scan&& s) {
    if (!opened) changed(s.file, "read without being opened");
    // Checked before the last chunk goes: a scan of one chunk is refused before any of it is used.
    now.n = done + fill, now.sum = sum.value();
    if (first) {
      if (seen) seen(s);
      rec->n += now.n;
      rec->scans.push_back(now);
    } else {
      const Seen& was = scans[k];
      if (now.n != was.n) changed(was.file, std::to_string(was.n) + " points then, " + std::to_string(now.n) + " now");
      if (now.sum != was.sum) changed(was.file, "its points differ");
    }
    hand_on();
    opened = false;
    ++k;
  });
  if (!first && k != scans.size()) changed(scans[k].file, std::to_string(k) + " scans read, " + std::to_string(scans.size()) + " the first time");
}

ReplayedPoints::ReplayedPoints(Reader read, const Context& ctx, const std::function<void(const io::Scan&)>& seen, std::vector<std::size_t> keep)
    : read_(std::move(read)), kept_idx_(std::move(keep)) {
  std::sort(kept_idx_.begin(), kept_idx_.end());
  kept_idx_.erase(std::unique(kept_idx_.begin(), kept_idx_.end()), kept_idx_.end());
  kept_xyz_.assign(3 * kept_idx_.size(), 0.f);
  std::size_t kept = 0;  // of kept_idx_ found so far (the passes go in index order)
  Recorded rec;
  stream(ctx, &rec, seen, [&](const PointChunk& c) {
    for (; kept < kept_idx_.size() && kept_idx_[kept] < c.first + c.n; ++kept)
      std::copy_n(c.xyz + 3 * (kept_idx_[kept] - c.first), 3, &kept_xyz_[3 * kept]);
    if (c.first == 0 && c.n)  // as SpilledPoints::add_scan
      for (int a = 0; a < 3; ++a) lo_[a] = hi_[a] = c.xyz[a];
    float lo[3] = {lo_[0], lo_[1], lo_[2]}, hi[3] = {hi_[0], hi_[1], hi_[2]};
    for (std::size_t i = 0; i < c.n; ++i)
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], c.xyz[3 * i + a]), hi[a] = std::max(hi[a], c.xyz[3 * i + a]);
    for (int a = 0; a < 3; ++a) lo_[a] = lo[a], hi_[a] = hi[a];
  });
  offset_ = rec.offset, n_ = rec.n, starts_ = std::move(rec.starts), scans_ = std::move(rec.scans);
  kept_idx_.resize(kept), kept_xyz_.resize(3 * kept);  // indices past the points read (NaNs dropped) are not kept
}

std::vector<float> ReplayedPoints::fetch(const std::vector<std::size_t>& idx) const {
  std::vector<float> out(3 * idx.size());
  for (std::size_t i = 0; i < idx.size(); ++i) {
    const auto it = std::lower_bound(kept_idx_.begin(), kept_idx_.end(), idx[i]);
    if (it == kept_idx_.end() || *it != idx[i]) return PointSource::fetch(idx);
    std::copy_n(&kept_xyz_[3 * static_cast<std::size_t>(it - kept_idx_.begin())], 3, &out[3 * i]);
  }
  if (rotated_) rotate_points(R_, out.data(), idx.size());
  return out;
}

void ReplayedPoints::set_rotation(const std::array<std::array<double, 3>, 3>& R) {
  R_ = R, rotated_ = true, bounds_stale_ = true;
}

void ReplayedPoints::for_each(const std::function<void(const PointChunk&)>& f) const { stream(Context{}, nullptr, nullptr, f); }

void ReplayedPoints::stream(const Context& ctx, Recorded* rec, const std::function<void(const io::Scan&)>& seen,
                            const std::function<void(const PointChunk&)>& f) const {
  // Three chunk buffers: one being filled by the reading thread, one waiting, one with f.
  constexpr int kBuffers = 3;
  std::vector<std::vector<float>> bufs(kBuffers, std::vector<float>(3 * SpilledPoints::kChunk));
  std::mutex m;
  std::condition_variable cv;
  std::vector<float*> free_bufs;
  for (auto& b : bufs) free_bufs.push_back(b.data());
  std::deque<PointChunk> full;
  bool finished = false, stop = false;
  std::exception_ptr error;
  std::thread reader([&] {
    try {
      pass(ctx, rec, [&] {
        std::unique_lock<std::mutex> l(m);
        cv.wait(l, [&] { return stop || !free_bufs.empty(); });
        if (stop) throw Stopped{};
        float* b = free_bufs.back();
        free_bufs.pop_back();
        return b;
      }, [&](const PointChunk& c) {
        if (rotated_ && !rec) rotate_points(R_, const_cast<float*>(c.xyz), c.n);
        std::lock_guard<std::mutex> l(m);
        full.push_back(c);
        cv.notify_all();
      }, seen);
    } catch (const Stopped&) {
    } catch (...) {
      std::lock_guard<std::mutex> l(m);
      error = std::current_exception();
    }
    std::lock_guard<std::mutex> l(m);
    finished = true;
    cv.notify_all();
  });
  try {
    for (;;) {
      PointChunk c;
      {
        std::unique_lock<std::mutex> l(m);
        cv.wait(l, [&] { return finished || !full.empty(); });
        if (full.empty()) break;
        c = full.front();
        full.pop_front();
      }
      f(c);
      std::lock_guard<std::mutex> l(m);
      free_bufs.push_back(const_cast<float*>(c.xyz));
      cv.notify_all();
    }
  } catch (...) {
    {
      std::lock_guard<std::mutex> l(m);
      stop = true;
      cv.notify_all();
    }
    reader.join();
    throw;
  }
  reader.join();
  if (error) std::rethrow_exception(error);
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
