#pragma once
// Stage `ingest`: what a cloud is before anything is fitted to it. Measures point spacing,
// noise and extent on sampled neighbourhoods, finds "up" from the data (the largest pair of
// parallel extended planes with the viewpoint between them and walls perpendicular to it)
// and levels the cloud; refuses clouds that cannot hold a room (too small, too sparse,
// units wrong). The job picks the sensor profile from the measures (job.hpp).
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"
#include "pipeline/core/point_source.hpp"

namespace roomtrace {

struct IngestOptions {
  int samples = 3000;              // neighbourhoods measured (random points, seeded)
  double level_min_deg = 1.0;      // deg, a found up this far from +z levels the cloud; nearer, the cloud stays
  bool level = true;               // false: never rotate (up is still measured and reported)
  double min_extent = 1.5;         // m, a room is at least this long across (its longer side)...
  double min_height = 1.5;         // m, ...and this high
  double max_extent = 1000;        // m, larger clouds are in other units (mm read as m): refused
  double max_spacing = 0.20;       // m, sparser clouds cannot hold walls: refused
  std::uint64_t random_seed = 1;
  void check() const;
};

struct CloudMeasures {
  std::size_t points = 0;
  std::array<double, 3> extent{0, 0, 0};  // m, bounding box edges (in the leveled frame)
  double spacing = 0;        // m, median distance to the nearest other point
  double noise = 0;          // m, median RMS of planar neighbourhoods' plane fits
  double neighbourhood = 0;  // m, radius of those neighbourhoods
  int samples = 0;           // neighbourhoods measured
};

struct FrameEstimate {
  bool found = false;                     // a floor/ceiling pair was seen
  bool leveled = false;                   // the cloud was rotated
  std::array<double, 3> up{0, 0, 1};      // the found up, input frame (unit)
  double tilt_deg = 0;                    // angle of `up` from the input's +z
  double separation = 0;                  // m, floor to ceiling along up
  double refined_deg = 0;                 // how far the walls moved up off the horizontal samples' mean
  std::array<std::array<double, 3>, 3> rotation{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};  // model = R · input (rows)
  std::string how;                        // what decided the sign (for warnings)
};

struct IngestResult {
  CloudMeasures measures;
  FrameEstimate frame;
  std::vector<std::string> warnings;
  double seconds = 0;
};

// Measures `cloud`, finds up (viewpoint: the scanner, or the cloud's centroid when none is
// known) and, when up is off +z by level_min_deg or more, rotates the cloud (points, the
// offset, a `normal` attribute) and the origins in place about the world origin. Throws
// InputError naming `name`, the measured spacing and extent when the cloud is too small,
// too sparse or too large for a room.
IngestResult ingest_cloud(PointCloud& cloud, std::vector<std::optional<Vec3d>>& origins, const std::string& name,
                          const IngestOptions& opt);

// The same over a stream (a few passes: the sampled points, then their neighbourhoods); the
// points are not touched: when frame.leveled, the caller applies frame.rotation to them
// (about the local origin). The origins are leveled here. also, if given, sees every chunk
// of the first full pass over the points, as they come (a job's voxel reduction rides on it).
IngestResult ingest_points(const PointSource& points, std::vector<std::optional<Vec3d>>& origins, const std::string& name,
                           const IngestOptions& opt, const std::function<void(const PointChunk&)>& also = {});
// The indices of the random points ingest_points fetches from a cloud of n points (in the
// order it draws them): a job that knows n before its first pass can keep them then.
std::vector<std::size_t> ingest_sample(std::size_t n, const IngestOptions& opt);

}  // namespace roomtrace
