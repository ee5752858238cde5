#pragma once
// The scan manifest (scans.json) and reading a job's scans into one world frame.
#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/io/readers.hpp"

namespace roomtrace::io {

struct ScanEntry {
  std::string file;        // resolved path
  std::string format;      // "" = detect
  std::string columns;
  std::string frame = "world";
  std::optional<Vec3d> origin;
  std::optional<Vec3d> position;                 // pose (frame "scanner")
  std::array<double, 4> quat_wxyz{1, 0, 0, 0};
  std::string pose_file;   // 3DTK, resolved
  std::string scan;        // E57: one scan by index or guid; "" = every scan in the file
};

struct Manifest {
  std::string path;
  double unit_scale = 1.0;  // to metres
  std::vector<ScanEntry> scans;
};

// Parses and validates (schemas/manifest.schema.json, then path safety); errors name file and field.
Manifest load_manifest(const std::string& path);

// Reads every scan of the manifest (or the plain files when there is none) into one shared
// offset, applies units and poses; origins come from the manifest, else from the file.
// An E57 file gives one Scan per scan it holds (each with its pose applied and its origin);
// a manifest pose on an E57 entry replaces the scan's own pose.
// The same, handing each scan to `each` as soon as it is read (a job keeps one scan at a
// time beside what it has merged, not every scan twice).
// `progress` (optional) gets the share of the inputs' bytes read so far, 0-1, once per read window.
// With base.on_points the points are streamed (ReadOptions::on_points), in the job's frame
// and shared offset, units and poses applied; `each` then gets each scan after its last
// window, without points (their count in cloud.streamed). base.on_open(path) is called
// before each input is opened.
void for_each_input(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base,
                    const std::function<void(Scan&&)>& each, const std::function<void(double)>& progress = {});

// The points each scan of the inputs promises, from the headers alone (nothing else is read):
// a job's size known before heavy work. A header that promises more than its file holds is
// refused here (InputError naming file, count and bytes). Text formats have no count: theirs
// is estimated from the file size and the lines of its first 64 KiB (exact = false).
struct InputCount {
  std::string file;
  std::uint64_t points = 0, bytes = 0;  // bytes: the file's size
  bool exact = true;
};
std::vector<InputCount> count_inputs(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base = {});
std::vector<Scan> read_inputs(const std::vector<std::string>& files, const Manifest* manifest,
                              const ReadOptions& base = {});

}  // namespace roomtrace::io
