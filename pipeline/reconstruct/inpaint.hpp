#pragma once
// Occlusion reconstruction (stage `reconstruct.inpaint`): the occluded cells of each
// surface's depth image are inpainted (OpenCV, Telea or Navier-Stokes), given the measured
// depth spread of that surface as Gaussian noise, and put back in 3D; with the measured
// surface points (clutter removed) they make the reconstructed cloud.
#include <cstdint>
#include <functional>
#include <string>

#include "pipeline/core/context.hpp"
#include "pipeline/occlusion/occlusion.hpp"

namespace roomtrace {

struct InpaintOptions {
  std::string method = "telea";  // telea | ns
  double radius = 0.06;          // m, neighbourhood the inpainting draws from
  double keep_band = 0.0;        // m, measured points within this of the plane are kept; 0 = 3 x the surface's spread (>= 1 cm)
  double opening_margin = 0.04;  // m, cells this close to an opening are not filled (its edge may be a cell off)
  std::uint64_t random_seed = 1; // the added noise
  void check() const;
};

struct InpaintSummary {
  std::size_t measured = 0, filled = 0;
  double seconds = 0;
  std::vector<std::pair<std::string, double>> sigma;  // per surface: measured depth spread (m)
};

// Returns the cloud (world offset of `full`) with attributes label (0 floor, 1 ceiling,
// 2 wall), surface (index into occ.surfaces) and source (0 measured, 1 reconstructed).
// Opening cells stay empty. The labels of `occ` must already have their openings.
PointCloud reconstruct_surfaces(const PointCloud& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                                const Context& ctx = {});
// The same points handed to `emit` (world position; values label, surface, source) as they
// are made, in the same order: the job writes them straight to reconstructed.ply.
using ReconstructEmit = std::function<void(const Vec3d& world, const float* values)>;
void reconstruct_surfaces(const PointCloud& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                          const ReconstructEmit& emit, const Context& ctx = {});
// Over a stream, in one pass (`also` sees its chunks too). The surfaces' spread is measured
// on every spread_step(full.size())-th point: `spread_sample` when the caller gathered those
// in an earlier pass, else gathered here (one more pass).
std::size_t spread_step(std::size_t points);
// `records`, when given, takes the measured points (most of them) instead of emit: each
// encoded on the core that found it (`encode`: `bytes` bytes a point, any thread), then
// handed over in order (`append`, this thread); the filled points still go to emit after them.
struct ReconstructRecords {
  std::size_t bytes = 0;
  std::function<void(const Vec3d& world, const float* values, char* out)> encode;
  std::function<void(const char* records, std::size_t n)> append;
  bool float_xyz = false;  // a record is float x, y, z, then the values' bytes (PlyPointSink::float_xyz)
};
void reconstruct_surfaces(const PointSource& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                          const ReconstructEmit& emit, const Context& ctx, const PointCloud* spread_sample,
                          const std::function<void(const PointChunk&)>& also = {}, const ReconstructRecords* records = nullptr);
// Appends the chunk's points whose index is a multiple of `step` to `sample` (its offset set by the caller).
void add_strided(const PointChunk& c, std::size_t step, PointCloud& sample);

}  // namespace roomtrace
