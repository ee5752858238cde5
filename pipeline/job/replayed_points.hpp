#pragma once
// A job's points replayed from its input files: each pass reads them again through the
// readers instead of a spill file, so a job of binary scans writes no copy of its points
// (2.5 GB on a 205 M point storey, written back to the disk although it is removed).
// A pass holds a few chunks of points, not a scan.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/core/point_source.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace {

class ReplayedPoints : public RotatablePoints {
 public:
  // What a Reader calls: open(path) before each input, points(xyz, n, offset) for each
  // window of its points, in order (io::ReadOptions::on_points), each(scan) after its last.
  struct Hooks {
    std::function<void(const std::string& path)> open;
    std::function<void(const float* xyz, std::size_t n, const Vec3d& offset)> points;
  };
  // Streams every scan, in order (the readers' for_each_input with the hooks set); the same
  // call must give the same scans each time, the files being unchanged.
  using Reader = std::function<void(const Context& ctx, const Hooks& hooks, const std::function<void(io::Scan&&)>& each)>;
  // The first pass (progress through ctx): each scan's count, offset, bounds and checksum are
  // kept; seen(scan) gets each scan after its points (origins, warnings). The points at the
  // indices `keep` are kept too: a fetch of those alone (ingest's sample) needs no pass.
  // That pass reads ahead on a thread of its own, as for_each.
  ReplayedPoints(Reader read, const Context& ctx, const std::function<void(const io::Scan&)>& seen, std::vector<std::size_t> keep = {});
  std::size_t size() const override { return n_; }
  const Vec3d& offset() const override { return offset_; }
  const std::vector<std::size_t>& scan_starts() const override { return starts_; }
  // The points as the spill would replay them: each scan re-based to the first one's offset,
  // in chunks of SpilledPoints::kChunk, read and decoded on a thread of their own while f
  // works on the chunk before (three chunks held, never a whole scan). InputError naming the
  // file when a scan is not what the first pass read: a file replaced, resized or written
  // since fails before any of its points are handed on; points that differ under the same
  // size and times fail when the scan has been read (its checksum), before its last chunk
  // goes, so the pass fails before it ends.
  void for_each(const std::function<void(const PointChunk&)>& f) const override;
  std::pair<std::array<float, 3>, std::array<float, 3>> bounds_local() const override;
  void set_rotation(const std::array<std::array<double, 3>, 3>& R) override;
  // From the kept points when every index is one of them, else by a pass.
  std::vector<float> fetch(const std::vector<std::size_t>& idx) const override;

 private:
  struct Seen {
    std::string file;
    std::uint64_t dev = 0, ino = 0, size = 0;
    std::int64_t mtime_ns = 0;
    std::size_t n = 0;
    Vec3d offset{0, 0, 0};
    std::uint64_t sum = 0;
  };
  // What the first pass finds.
  struct Recorded {
    Vec3d offset{0, 0, 0};
    bool have_offset = false;
    std::size_t n = 0;
    std::vector<std::size_t> starts;
    std::vector<Seen> scans;
  };
  // One pass: every scan's points re-based to the first scan's offset (as spill_inputs does)
  // into chunks taken from `take_buffer`, each handed to `emit`; checked against scans_, or,
  // the first time, recorded into *rec (and each scan given to seen).
  void pass(const Context& ctx, Recorded* rec, const std::function<float*()>& take_buffer, const std::function<void(const PointChunk&)>& emit,
            const std::function<void(const io::Scan&)>& seen) const;
  // A pass on a thread of its own, f given its chunks in order on this one.
  void stream(const Context& ctx, Recorded* rec, const std::function<void(const io::Scan&)>& seen, const std::function<void(const PointChunk&)>& f) const;
  Reader read_;
  Vec3d offset_{0, 0, 0};
  std::size_t n_ = 0;
  std::vector<std::size_t> starts_;
  std::vector<Seen> scans_;
  std::array<float, 3> lo_{}, hi_{};
  std::vector<std::size_t> kept_idx_;  // sorted, unique
  std::vector<float> kept_xyz_;        // theirs, unrotated
  bool rotated_ = false;
  std::array<std::array<double, 3>, 3> R_{};
  mutable bool bounds_stale_ = false;
};

// True when every input is a format the readers stream about as fast as a spill file is
// read (binary PLY, binary PCD, LAS): such a job replays its inputs instead of spilling them.
// E57 and text formats are slow to parse and are spilled.
bool inputs_replay_fast(const std::vector<std::string>& files, const io::Manifest* manifest, const std::string& format);

}  // namespace roomtrace
