#pragma once
// One reconstruction job, end to end (io -> preprocess -> planes -> room -> occlusion ->
// export), shared by `roomtrace reconstruct` and the daemon's workers.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/ingest/ingest.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/occlusion/occlusion.hpp"
#include "pipeline/openings/openings.hpp"
#include "pipeline/reconstruct/inpaint.hpp"
#include "pipeline/planes/planes.hpp"
#include "pipeline/preprocess/voxel.hpp"
#include "pipeline/room/room.hpp"
#include "pipeline/room/storey.hpp"

namespace roomtrace {

struct JobInputs {
  std::vector<std::string> files;  // scan files
  std::string manifest;            // scans.json (may be empty when files are given)
  std::string format, columns;     // forced format / text columns of `files`
};

struct JobOptions {
  std::string profile = "auto";  // auto (picked from the measured spacing and noise) | laser | rgbd | sparse
  nlohmann::json overrides = nlohmann::json::object();  // the options read from JSON, applied again over the profile auto picks
  IngestOptions ingest;
  std::string method = "rht";  // plane detection: rht | ransac
  std::uint64_t seed = 1;      // seed of every randomized stage (overrides the stages' own)
  VoxelOptions voxel;
  RhtOptions rht;
  RansacOptions ransac;
  RoomOptions room;
  OcclusionOptions occlusion;
  OpeningOptions openings;
  InpaintOptions inpaint;
  bool debug_images = false;   // OUT/debug/<wall>_{edges,lines,candidates}.png
  double wall_thickness = 0.20;  // m, IFC walls (model.ifc)
  double slab_thickness = 0.20;  // m, IFC floor slab
  std::string job_id = "local";  // seeds the IFC GlobalIds (the daemon: the job id)
  std::uint64_t memory_mb = 0;   // MiB the job may use (budget.hpp's estimate); a larger job is refused up front; 0 = no budget
  // Spill the points to OUT/points.spill.tmp even when the inputs could be replayed (inputs
  // that may change while the job runs).
  bool spill_points = false;
  std::string memory_option = "memory_mb";  // how a user changes it, named in the refusal (the daemon: its job_memory_mb)
  void check() const;
};

// Sensor profiles: "laser" (the defaults), "rgbd" (RGB-D reconstructions: plane and room
// tolerances for sparse, noisy, slightly leaning walls), "sparse" (merged clouds resampled to
// a few cm: rgbd's tolerances, grids following the spacing) or "auto" (the default: one of
// them picked by run_job from the cloud's measures). OptionError for another name.
// `spacing` (m): the grids of the sparse profile (explicit --profile sparse: 6 cm, the
// resampling merged clouds come with; auto: the measured spacing). Returns "field=value" of
// each option set beyond the profile's fixed tolerances.
std::vector<std::string> apply_profile(const std::string& name, JobOptions& o, double spacing = 0.06);

// What `auto` picks for a cloud with these measures, and why (one line).
std::string pick_profile(const CloudMeasures& m, std::string& reason);
// Surface grids, occupancy voxels and plane patches no finer than the point spacing allows
// (a wall sampled every 6 cm on a 2 cm grid is a sieve); returns "field=value" of each change.
std::vector<std::string> scale_to_spacing(double spacing, JobOptions& o);
// openings.reveal from the measured noise: under the RGB-D profile's 0.45 cm, where no origin
// is known, a cell 1 cm behind the wall plane among recessed ones is recessed (a pane's frame,
// a reveal; the default), noisier clouds keep the profile's (= recess); returns "field=value" of the change.
std::vector<std::string> scale_to_noise(double noise, JobOptions& o);
// Plane budget (max_planes) following the footprint (extent in m): a storey has more planes than a room.
std::vector<std::string> scale_to_extent(const std::array<double, 3>& extent, JobOptions& o);

// Reads {"profile" (applied first), "memory_mb", "ingest": {...}, "method", "seed", "voxel": {...}, "rht": {...}, "ransac": {...}, "room": {...},
// "occlusion": {...}, "openings": {...}, "inpaint": {...}} over the defaults; OptionError naming `where` and the field.
void read_job_options(const nlohmann::json& j, const std::string& where, JobOptions& o);

// The points each scan promises, from the headers alone (io::count_inputs).
std::vector<io::InputCount> count_job_inputs(const JobInputs& in);
// Reads every scan (one shared offset); InputError when nothing is given.
std::vector<io::Scan> load_inputs(const JobInputs& in);
// All scans in one cloud (attribute scan_id added), offsets shared.
PointCloud merge_scans(const std::vector<io::Scan>& scans);
// What a job keeps of its inputs: every scan's positions (float xyz at the first scan's
// offset; attributes are not used and not kept), read one scan at a time, so memory holds
// one scan, never the job; spilled to a file, or replayed from the inputs.
struct SpilledInputs {
  std::unique_ptr<RotatablePoints> points;
  std::vector<std::optional<Vec3d>> origins;  // per scan
  std::vector<std::string> files, warnings;   // per scan; the readers' warnings
};
// Progress of stage "io" (the share of the inputs' bytes read) through ctx.
SpilledInputs spill_inputs(const JobInputs& in, const std::string& path, const Context& ctx = {});
// The same points, read again from the inputs at each pass (ReplayedPoints): nothing written.
// The points at the indices `keep` (ingest's sample of the promised count) are kept on the way.
SpilledInputs replay_inputs(const JobInputs& in, const Context& ctx = {}, std::vector<std::size_t> keep = {});
// Whether every input replays about as fast as a spill file (binary PLY and PCD, LAS).
bool inputs_replay_fast(const JobInputs& in);
// A JSON file; InputError naming the file when it cannot be read or parsed.
nlohmann::json load_json_file(const std::string& path);

struct JobResult {
  nlohmann::json model;                // what OUT/model.json holds
  std::vector<std::string> artifacts;  // paths relative to the output folder
};

// Runs the job and writes its artifacts into out_dir (each atomically). Throws InputError,
// OptionError, RoomError or Cancelled; progress goes to ctx.
// on_memory (optional) is called after each memory estimate passed the job's own budget and
// before that memory is taken: what is "inputs", "grid", then "surfaces" (the last); the
// daemon's run-job blocks in it until the daemon's total has room for the estimate.
using MemoryHook = std::function<void(double mib, const std::string& what)>;
JobResult run_job(const JobInputs& in, const JobOptions& opt, const std::string& out_dir, const Context& ctx = {}, const MemoryHook& on_memory = {});

// Caps every parallel stage of this process (the pipeline's own thread pools and OpenCV's)
// at n threads; 0 = all cores (the default). `roomtrace run-job --threads N`, set by the
// daemon's `job_threads`.
void set_job_threads(int n);

}  // namespace roomtrace
