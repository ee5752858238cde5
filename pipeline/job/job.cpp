#include "pipeline/job/job.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <future>
#include <filesystem>
#include <fstream>
#include <functional>
#include <malloc.h>
#include <memory>
#include <opencv2/core/utility.hpp>

#include "export/exporters.hpp"
#include "export/plan.hpp"
#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_fields.hpp"
#include "pipeline/core/parallel.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/job/budget.hpp"
#include "pipeline/job/replayed_points.hpp"
#include "pipeline/occlusion/occlusion_json.hpp"
#include "pipeline/openings/openings_json.hpp"
#include "pipeline/planes/planes_json.hpp"
#include "pipeline/room/room_json.hpp"

namespace roomtrace {
namespace fs = std::filesystem;
using nlohmann::json;

void JobOptions::check() const {
  if (profile != "auto" && profile != "laser" && profile != "rgbd" && profile != "sparse")
    throw OptionError("profile = \"" + profile + "\": must be auto, laser, rgbd or sparse");
  ingest.check();
  if (method != "rht" && method != "ransac") throw OptionError("method = \"" + method + "\": must be rht or ransac");
  voxel.check();
  method == "rht" ? rht.check() : ransac.check();
  room.check();
  occlusion.check();
  openings.check();
  inpaint.check();
  if (!(wall_thickness > 0)) throw OptionError("ifc.wall_thickness = " + std::to_string(wall_thickness) + ": must be positive");
  if (!(slab_thickness > 0)) throw OptionError("ifc.slab_thickness = " + std::to_string(slab_thickness) + ": must be positive");
}

namespace {
// auto's thresholds (measured: see README "Sensor profiles").
constexpr double kSparseSpacing = 0.035;  // m
constexpr double kRgbdNoise = 0.0045;     // m

void apply_rgbd(JobOptions& o) {
  // RGB-D reconstructions (ScanNet-like meshes' vertices): sparser and noisier than a laser
  // scan, walls drifting a few degrees from vertical. Measured on ScanNet scene0451_01: its
  // walls lean 1-4 degrees and have an RMS of 0.5-1.1 cm; furniture slices mixed into one
  // plane have 1.5-2.5 cm, so max_rms 1.8 cm keeps the walls and drops most of those.
  PlaneFitOptions& f = o.rht.fit;
  f.min_inliers = 40, f.patch_cell = 0.3, f.max_rms = 0.018, f.distance_tolerance = 0.05, f.min_area = 0.02;
  o.rht.accumulator_threshold = 8, o.rht.angle_step_deg = 5, o.rht.rho_step = 0.1, o.rht.max_point_distance = 0.6;
  o.ransac.fit = f;
  o.ransac.max_point_distance = 0.6;
  o.room.angle_epsilon_deg = 5;
  // The sweep rarely reaches the top of a wall: on scene0451_01 the walls end 0.4-0.5 m under
  // the ceiling seen beside them.
  o.room.wall_top_tolerance = 0.6;
  // Depth noise puts a seen wall's cells a centimetre or two behind its plane: on ScanNet
  // scene0451_01 recess 1 cm (every cell) gives openings P 0.25 / R 0.14, 2 cm 0.80 / 0.57,
  // 3 cm 0.86 / 0.86, 4.5 cm 1.00 / 0.86; so no shallower reveal either.
  o.openings.reveal = o.openings.recess;
}
}  // namespace

std::vector<std::string> apply_profile(const std::string& name, JobOptions& o, double spacing) {
  if (name != "auto" && name != "laser" && name != "rgbd" && name != "sparse")
    throw OptionError("profile = \"" + name + "\": must be auto, laser, rgbd or sparse");
  o.profile = name;
  std::vector<std::string> set;
  if (name == "rgbd" || name == "sparse") apply_rgbd(o);
  if (name == "sparse") {
    set = scale_to_spacing(spacing, o);
    // Sparse clouds leave wall stretches unseen: a cut along an unseen line costs less, so a
    // room with a gap in its walls still closes (ScanNet scene0000_00: no room at 1.0).
    o.room.smoothness = 0.3;
    set.push_back("room.smoothness=0.3");
  }
  return set;
}

std::string pick_profile(const CloudMeasures& m, std::string& reason) {
  auto cm = [](double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f cm", v * 100);
    return std::string(b);
  };
  const std::string seen = "point spacing " + cm(m.spacing) + ", noise " + cm(m.noise) + " (median plane-fit RMS over " + cm(m.neighbourhood) + " neighbourhoods)";
  if (m.spacing >= kSparseSpacing) return reason = seen + ": spacing at least " + cm(kSparseSpacing) + ", a resampled merged cloud", "sparse";
  if (m.noise >= kRgbdNoise) return reason = seen + ": noise at least " + cm(kRgbdNoise) + ", an RGB-D reconstruction", "rgbd";
  reason = seen + ": a laser scan";
  return "laser";
}

std::vector<std::string> scale_to_spacing(double s, JobOptions& o) {
  std::vector<std::string> set;
  auto raise = [&](const char* name, double& v, double want) {
    want = std::round(want * 1000) / 1000;
    if (want > v) {
      v = want;
      char b[64];
      std::snprintf(b, sizeof b, "%s=%g", name, v);
      set.push_back(b);
    }
  };
  // A cell holds a point or two of a seen wall; the rays' voxels are closed over a wall.
  raise("occlusion.cell", o.occlusion.cell, 1.2 * s);
  raise("occlusion.voxel", o.occlusion.voxel, 1.5 * s);
  raise("occlusion.gap_fill", o.occlusion.gap_fill, 3 * s);
  raise("rht.fit.patch_cell", o.rht.fit.patch_cell, 3 * s);
  o.ransac.fit.patch_cell = o.rht.fit.patch_cell;
  // The same patch area holds fewer points.
  const int mi = std::max(30, static_cast<int>(o.rht.fit.min_inliers * std::min(1.0, std::pow(0.02 / s, 2))));
  if (mi < o.rht.fit.min_inliers) o.rht.fit.min_inliers = o.ransac.fit.min_inliers = mi, set.push_back("rht.fit.min_inliers=" + std::to_string(mi));
  return set;
}

std::vector<std::string> scale_to_noise(double noise, JobOptions& o) {
  const double fine = OpeningOptions{}.reveal;
  if (!(noise < kRgbdNoise) || o.openings.reveal <= fine) return {};
  o.openings.reveal = fine;
  char b[48];
  std::snprintf(b, sizeof b, "openings.reveal=%g", fine);
  return {b};
}

std::vector<std::string> scale_to_extent(const std::array<double, 3>& ext, JobOptions& o) {
  // A storey of many rooms has many more planes than one room: about one per 10 m² of footprint.
  const int want = std::clamp(static_cast<int>(ext[0] * ext[1] / 10), 60, 400);
  if (want <= o.rht.fit.max_planes) return {};
  o.rht.fit.max_planes = o.ransac.fit.max_planes = want;
  return {"rht.fit.max_planes=" + std::to_string(want)};
}

void read_job_options(const json& j, const std::string& where, JobOptions& o) {
  JsonFields root(j, where);
  std::string profile;
  root.get("profile", profile);
  if (!profile.empty()) {
    try {
      apply_profile(profile, o);
    } catch (const OptionError& e) {
      throw OptionError(where + ": " + e.what());
    }
  }
  for (auto& [k, v] : j.items())
    if (k != "profile") o.overrides[k] = v;
  root.get("method", o.method).get("seed", o.seed).get("memory_mb", o.memory_mb);
  root.object("ingest", [&](JsonFields& s) {
    s.get("samples", o.ingest.samples).get("level_min_deg", o.ingest.level_min_deg).get("level", o.ingest.level)
        .get("min_extent", o.ingest.min_extent).get("min_height", o.ingest.min_height).get("max_extent", o.ingest.max_extent)
        .get("max_spacing", o.ingest.max_spacing);
  });
  root.object("ifc", [&](JsonFields& s) { s.get("wall_thickness", o.wall_thickness).get("slab_thickness", o.slab_thickness); });
  o.voxel.random_seed = o.rht.random_seed = o.ransac.random_seed = o.inpaint.random_seed = o.seed;
  root.object("voxel", [&](JsonFields& s) { s.get("voxel_size", o.voxel.voxel_size).get("random_seed", o.voxel.random_seed); })
      .object("rht", [&](JsonFields& s) { read_options(s, o.rht); })
      .object("ransac", [&](JsonFields& s) { read_options(s, o.ransac); })
      .object("room", [&](JsonFields& s) { read_options(s, o.room); })
      .object("occlusion", [&](JsonFields& s) { read_options(s, o.occlusion); })
      .object("openings", [&](JsonFields& s) { read_options(s, o.openings); })
      .object("inpaint", [&](JsonFields& s) {
        s.get("method", o.inpaint.method).get("radius", o.inpaint.radius).get("keep_band", o.inpaint.keep_band).get("random_seed", o.inpaint.random_seed)
            .get("opening_margin", o.inpaint.opening_margin);
      })
      .finish();
}

namespace {
// The manifest and read options of a job's inputs, handed to fn.
void with_inputs(const JobInputs& a, const std::function<void(const io::Manifest*, const io::ReadOptions&)>& fn, bool xyz_only = false) {
  if (a.files.empty() && a.manifest.empty()) throw InputError("give at least one INPUT file or --manifest");
  std::unique_ptr<io::Manifest> m;
  if (!a.manifest.empty()) m = std::make_unique<io::Manifest>(io::load_manifest(a.manifest));
  io::ReadOptions ro;
  ro.format = a.format;
  ro.columns = a.columns;
  ro.xyz_only = xyz_only;
  fn(m.get(), ro);
}
void each_input(const JobInputs& a, const std::function<void(io::Scan&&)>& each, const Context& ctx = {}, bool xyz_only = false) {
  with_inputs(a, [&](const io::Manifest* m, const io::ReadOptions& ro) {
    io::for_each_input(a.files, m, ro, each, [&](double f) { ctx.progress("io", 100 * f); });
  }, xyz_only);
}
}  // namespace

std::vector<io::InputCount> count_job_inputs(const JobInputs& a) {
  std::vector<io::InputCount> c;
  with_inputs(a, [&](const io::Manifest* m, const io::ReadOptions& ro) { c = io::count_inputs(a.files, m, ro); });
  return c;
}

std::vector<io::Scan> load_inputs(const JobInputs& a) {
  std::vector<io::Scan> out;
  each_input(a, [&](io::Scan&& s) { out.push_back(std::move(s)); });
  return out;
}

SpilledInputs spill_inputs(const JobInputs& a, const std::string& path, const Context& ctx) {
  SpilledInputs out;
  // Each window of points goes to the spill file as it is read, re-based to the first scan's
  // offset in float: no scan is held whole (an E57 file's scans were, all of them, until
  // its last was read: `large` as one E57 peaked at 848 MiB).
  std::unique_ptr<SpilledPoints> points;
  bool next_scan = false;  // the next window starts a scan
  std::vector<float> moved;
  with_inputs(a, [&](const io::Manifest* m, const io::ReadOptions& base) {
    io::ReadOptions ro = base;
    ro.on_open = [&](const std::string&) { next_scan = true; };
    ro.on_scan = [&] { next_scan = true; };
    ro.on_points = [&](const float* xyz, std::size_t n, const Vec3d& at) {
      if (!points) points = std::make_unique<SpilledPoints>(path, at);
      if (next_scan) points->begin_scan(), next_scan = false;  // a scan without points begins none (and is no scan)
      if (at == points->offset()) return points->append(xyz, n);
      moved.resize(3 * n);
      rebase_points(xyz, n, at, points->offset(), moved.data());
      points->append(moved.data(), n);
    };
    io::for_each_input(a.files, m, ro, [&](io::Scan&& s) {
      for (auto& w : s.warnings) out.warnings.push_back(w);
      out.origins.push_back(s.cloud.origin);
      out.files.push_back(s.file);
    }, [&](double f) { ctx.progress("io", 100 * f); });
  }, /*xyz_only=*/true);
  if (!points) points = std::make_unique<SpilledPoints>(path, Vec3d{0, 0, 0});
  if (points->scan_starts().size() != out.origins.size())  // every scan handed on its points before it came back
    throw std::logic_error("spill: " + std::to_string(points->scan_starts().size()) + " scans spilled, " + std::to_string(out.origins.size()) + " read");
  points->finish();
  out.points = std::move(points);
  return out;
}

bool inputs_replay_fast(const JobInputs& a) {
  if (a.files.empty() && a.manifest.empty()) return false;
  std::unique_ptr<io::Manifest> m;
  if (!a.manifest.empty()) m = std::make_unique<io::Manifest>(io::load_manifest(a.manifest));
  return inputs_replay_fast(a.files, m.get(), a.format);
}

SpilledInputs replay_inputs(const JobInputs& a, const Context& ctx, std::vector<std::size_t> keep) {
  SpilledInputs r;
  // The manifest is read once: every pass reads the files it named then.
  std::shared_ptr<const io::Manifest> m;
  if (!a.manifest.empty()) m = std::make_shared<const io::Manifest>(io::load_manifest(a.manifest));
  io::ReadOptions ro;
  ro.format = a.format, ro.columns = a.columns, ro.xyz_only = true;  // as spill_inputs reads them
  ReplayedPoints::Reader read = [files = a.files, m, ro](const Context& c, const ReplayedPoints::Hooks& hooks, const std::function<void(io::Scan&&)>& each) {
    std::function<void(double)> progress;
    if (c.on_progress) progress = [&c](double f) { c.progress("io", 100 * f); };
    io::ReadOptions o = ro;
    o.on_open = hooks.open, o.on_points = hooks.points;
    io::for_each_input(files, m.get(), o, each, progress);
  };
  r.points = std::make_unique<ReplayedPoints>(read, ctx, [&](const io::Scan& s) {
    for (auto& w : s.warnings) r.warnings.push_back(w);
    r.origins.push_back(s.cloud.origin);
    r.files.push_back(s.file);
  }, std::move(keep));
  return r;
}

json load_json_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open");
  try {
    return json::parse(f);
  } catch (const json::exception& e) {
    throw InputError(path + ": invalid JSON: " + e.what());
  }
}

PointCloud merge_scans(const std::vector<io::Scan>& scans) {
  PointCloud all;
  for (std::size_t k = 0; k < scans.size(); ++k) {
    PointCloud c = scans[k].cloud;
    Attribute& s = c.attribute("scan_id");
    std::fill(s.data.begin(), s.data.end(), static_cast<float>(k));
    all.append(c);
  }
  return all;
}

void set_job_threads(int n) {
  set_max_threads(n);
  cv::setNumThreads(n > 0 ? n : -1);  // -1: OpenCV's default (all cores)
}

JobResult run_job(const JobInputs& in, const JobOptions& given, const std::string& out_dir, const Context& ctx, const MemoryHook& on_memory) {
  // A spill file left in this folder by a run killed with -9 is of no use, and as large as the inputs.
  std::error_code stale;
  fs::remove(fs::path(out_dir) / "points.spill.tmp", stale);
  // So are the temp names of a run killed before its artifacts were committed ("NAME.tmp-PID").
  for (const fs::path& d : {fs::path(out_dir), fs::path(out_dir) / "surfaces"})
    for (auto& e : fs::directory_iterator(d, stale)) {
      const std::string n = e.path().filename().string();
      const auto at = n.rfind(".tmp-");
      if (at != std::string::npos && at + 5 < n.size() && n.find_first_not_of("0123456789", at + 5) == std::string::npos) fs::remove(e.path(), stale);
    }
  given.check();
  // One heap for every thread: the parallel stages' workers allocate (voxel parts, kept
  // points), and a thread arena's top is never given back by malloc_trim, so each stage's
  // peak would carry the last one's leftovers (large: +40 MiB at planes and occlusion).
  // Measured on large: the same user and system time as with per-thread arenas.
  mallopt(M_ARENA_MAX, 1);
  JobOptions opt = given;  // the whole job is validated before heavy work
  fs::create_directories(out_dir);
  // Every artifact is flushed in one go at the end (a crash before leaves temp names only).
  ArtifactBatch batch(out_dir);
  json timings = json::object(), cpu = json::object(), memory = json::object();
  RssSampler rss;
  auto stage = [&](const char* name, auto&& fn) {
    ctx.check_cancel();
    ctx.progress(name, 0);
    const double t0 = now_seconds(), c0 = cpu_seconds();
    rss.restart();
    auto r = fn();
    // The CLI keeps freed memory in the heap (main.cpp); a stage's large temporaries go
    // back to the system here, so the next stage starts from what is really held.
    malloc_trim(0);
    timings[name] = now_seconds() - t0;
    cpu[name] = std::round(1000 * (cpu_seconds() - c0)) / 1000;  // over the wall time: how many cores the stage kept busy
    memory[name] = std::round(rss.restart());
    ctx.progress(name, 100);
    return r;
  };
  // The raw points are read once and replayed by each stage that needs them at full
  // resolution: from the inputs themselves when they are binary scans (nothing written), or
  // from a spill file in the output folder (removed when the job ends, however).
  // The job's size from the headers, against its budget, before any scan is read.
  const MemoryBudget budget{opt.memory_mb, opt.memory_option};
  MemoryEstimate promised = check_input_memory(count_job_inputs(in), budget);
  if (on_memory) on_memory(promised.mib(), "inputs");
  const bool replayed = !opt.spill_points && inputs_replay_fast(in);
  SpilledInputs loaded = stage("io", [&] {
    // The binary headers' count is the points' unless some are NaN: then ingest's fetch
    // misses the kept ones and makes a pass.
    return replayed ? replay_inputs(in, ctx, ingest_sample(promised.points, opt.ingest)) : spill_inputs(in, (fs::path(out_dir) / "points.spill.tmp").string(), ctx);
  });
  std::vector<std::string> warnings = std::move(loaded.warnings);
  std::vector<std::optional<Vec3d>> scan_origins = std::move(loaded.origins);
  for (std::size_t k = 0; k < scan_origins.size(); ++k)
    if (!scan_origins[k]) warnings.push_back(loaded.files[k] + ": no scanner origin known");
  RotatablePoints& all = *loaded.points;
  const std::size_t n_scans = scan_origins.size();
  const std::string name = n_scans == 1 ? loaded.files[0] : !in.manifest.empty() ? in.manifest : std::to_string(n_scans) + " scans";
  const std::size_t n_in = all.size();
  // Measure the cloud, level it when it is not z-up, and pick the profile it needs.
  // The voxel reduction rides on ingest's pass over the points, with the options given: it
  // is kept when ingest leaves the frame as it is and the profile picked keeps the voxel
  // options (they are not a profile's), else made again by a pass of its own.
  std::optional<VoxelReducer> early;
  early.emplace(all, opt.voxel);
  IngestResult ing = stage("ingest", [&] {
    const double total = static_cast<double>(std::max<std::size_t>(1, all.size()));
    IngestResult r = ingest_points(all, scan_origins, name, opt.ingest, [&](const PointChunk& c) {
      ctx.check_cancel();
      early->add(c);
      ctx.progress("ingest", 100.0 * static_cast<double>(c.first + c.n) / total);
    });
    if (r.frame.leveled) all.set_rotation(r.frame.rotation);  // every later pass sees the leveled points
    return r;
  });
  for (auto& w : ing.warnings) warnings.push_back(w);
  json jprofile = {{"requested", given.profile}};
  {
    std::string reason;
    const std::string picked = pick_profile(ing.measures, reason);
    jprofile["measured_suggests"] = picked;
    jprofile["reason"] = reason;
    if (given.profile == "auto") {
      // The profile, then the grids the spacing needs, then the user's own keys (they win).
      JobOptions a;
      std::vector<std::string> set = apply_profile(picked, a, std::max(0.02, ing.measures.spacing));
      for (auto& x : scale_to_spacing(ing.measures.spacing, a)) set.push_back(x);
      for (auto& x : scale_to_extent(ing.measures.extent, a)) set.push_back(x);
      const std::vector<std::string> by_noise = scale_to_noise(ing.measures.noise, a);
      read_job_options(given.overrides, "options", a);
      a.profile = "auto", a.method = given.method, a.seed = given.seed, a.debug_images = given.debug_images, a.job_id = given.job_id, a.spill_points = given.spill_points;
      a.voxel.random_seed = given.voxel.random_seed, a.rht.random_seed = given.rht.random_seed, a.ransac.random_seed = given.ransac.random_seed;
      a.inpaint.random_seed = given.inpaint.random_seed;
      a.check();
      opt = a;
      jprofile["picked"] = picked;
      jprofile["spacing_scaled"] = set;
      if (!by_noise.empty()) jprofile["noise_scaled"] = by_noise;
      if (picked != "laser" || !set.empty() || !by_noise.empty()) {
        std::string w = "profile auto: " + picked + " (" + reason + ")";
        if (!set.empty()) {
          w += "; grids follow the spacing and extent:";
          for (auto& x : set) w += " " + x;
        }
        if (!by_noise.empty()) {
          w += "; openings follow the noise:";
          for (auto& x : by_noise) w += " " + x;
        }
        warnings.push_back(w);
      }
    } else {
      jprofile["picked"] = given.profile;
    }
  }
  promised.points = std::max<std::uint64_t>(promised.points, n_in);
  const bool origins_known = std::any_of(scan_origins.begin(), scan_origins.end(), [](auto& o) { return o.has_value(); });
  MemoryEstimate mem = check_grid_memory(promised, ing.measures.extent, origins_known, opt.occlusion, budget);
  if (on_memory) on_memory(mem.mib(), "grid");
  const VoxelOptions& ev = given.voxel;
  if (ing.frame.leveled || ev.voxel_size != opt.voxel.voxel_size || ev.random_seed != opt.voxel.random_seed || ev.pick != opt.voxel.pick) early.reset();
  PointCloud cloud = stage("preprocess.voxel", [&] { return reduced_cloud(all, early ? early->finish(ctx) : voxel_reduce_stream(all, opt.voxel, ctx)); });
  early.reset();
  const bool rht = opt.method == "rht";
  PlanesResult pr = stage(rht ? "planes.rht" : "planes.ransac",
                          [&] { return rht ? detect_planes_rht(cloud, opt.rht, ctx) : detect_planes_ransac(cloud, opt.ransac, ctx); });
  for (auto& w : pr.summary.warnings) warnings.push_back(w);
  Storey storey = stage("room", [&] { return build_storey(cloud, pr, scan_origins, opt.room); });
  for (auto& w : storey.summary.warnings) warnings.push_back(w);
  // label_occlusion keeps a grid per room only when no scanner is known (its rooms' origins estimated).
  const MemoryEstimate planned = check_surface_memory(mem, storey.rooms, origins_known, opt.occlusion, budget);
  if (on_memory) on_memory(planned.mib(), "surfaces");
  // Every room's surfaces, labelled with every scanner (rays pass through doors), from one
  // pass over the points, which also samples them for the surfaces' spread (inpainting).
  OcclusionResult occ;
  OpeningsResult ops;
  std::vector<std::size_t> room_first;  // index of each room's first surface in occ.surfaces
  PointCloud spread;
  spread.set_offset(all.offset());
  stage("occlusion.raytrace", [&] {
    const std::size_t step = spread_step(all.size());
    std::vector<OcclusionResult> per = label_occlusion(all, storey.rooms, scan_origins, opt.occlusion, ctx, [&](const PointChunk& c) { add_strided(c, step, spread); });
    for (OcclusionResult& r : per) {
      room_first.push_back(occ.surfaces.size());
      for (auto& s : r.surfaces) occ.surfaces.push_back(std::move(s));
      OcclusionSummary& a = occ.summary;
      a.cells += r.summary.cells, a.rays += r.summary.rays, a.voxel_steps += r.summary.voxel_steps;
      a.scanners = r.summary.scanners, a.origin_estimated = a.origin_estimated || r.summary.origin_estimated;
      a.voxel = r.summary.voxel, a.spacing = r.summary.spacing;  // the same for every room
      a.seconds += r.summary.seconds, a.ray_seconds += r.summary.ray_seconds;
      for (auto& w : r.summary.warnings)
        // With several rooms a scanner in the next room is expected, not a mistake.
        if (storey.rooms.size() == 1 || w.find("outside the room outline") == std::string::npos)
          if (std::find(a.warnings.begin(), a.warnings.end(), w) == a.warnings.end()) a.warnings.push_back(w);
    }
    return 0;
  });
  for (auto& w : occ.summary.warnings) warnings.push_back(w);
  auto room_of = [&](std::size_t k) {
    std::size_t r = 0;
    while (r + 1 < room_first.size() && room_first[r + 1] <= k) ++r;
    return r;
  };
  OpeningOptions oo = opt.openings;
  if (opt.debug_images && oo.debug_dir.empty()) oo.debug_dir = (fs::path(out_dir) / "debug").string();
  std::vector<DoorSeen> doors;
  stage("openings.svm", [&] {
    std::vector<double> floor_z(occ.surfaces.size());
    for (std::size_t k = 0; k < floor_z.size(); ++k) floor_z[k] = storey.rooms[room_of(k)].floor_z;
    // The two sides of each wall element: faces whose normals point apart.
    std::map<std::string, Vec3d> normal;
    for (const RoomModel& r : storey.rooms)
      for (const RoomSurface& s : r.surfaces) normal[s.id] = s.normal;
    std::vector<std::pair<std::string, std::string>> opposite;
    for (const WallElement& e : storey.walls)
      for (const std::string& a : e.faces)
        for (const std::string& b : e.faces) {
          const Vec3d &na = normal[a], &nb = normal[b];
          if (na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2] < -0.5) opposite.push_back({a, b});
        }
    ops = detect_openings(occ, floor_z, oo, ctx, &all, opposite);  // ids O1, O2, ... over the storey, room by room
    for (const WallOpenings& w : ops.walls)
      for (const Opening& op : w.openings) {
        if (op.kind != "door") continue;
        for (std::size_t k = 0; k < occ.surfaces.size(); ++k)
          if (occ.surfaces[k].id == w.surface) {
            const std::size_t r = room_of(k);
            const RoomSurface& s = storey.rooms[r].surfaces[k - room_first[r]];
            DoorSeen d{storey.rooms[r].id, s.id, op.id, {0, 0, 0}, s.normal, op.width};
            for (auto& c : op.corners)
              for (int i = 0; i < 3; ++i) d.centre[i] += c[i] / op.corners.size();
            doors.push_back(d);
          }
      }
    return 0;
  });
  // The surface images depend on the labels alone (openings in them now): they are encoded
  // on every core while inpainting runs, the largest first so that the floor and ceiling do
  // not end up on one (zlib is the cost; inpainting leaves a core idle in its serial parts).
  std::atomic<std::size_t> images_done{0};
  std::future<void> images = std::async(std::launch::async, [&] {
    std::vector<std::size_t> big(occ.surfaces.size());
    for (std::size_t k = 0; k < big.size(); ++k) big[k] = k;
    std::stable_sort(big.begin(), big.end(), [&](std::size_t a, std::size_t b) { return occ.surfaces[a].labels.data.size() > occ.surfaces[b].labels.data.size(); });
    fs::create_directories(fs::path(out_dir) / "surfaces");
    parallel_for(big.size(), 0, [&](std::size_t j) {
      ctx.check_cancel();
      write_surface_images(occ.surfaces[big[j]], (fs::path(out_dir) / "surfaces").string());
      ++images_done;
    });
  });
  // The last pass: the measured surface points into reconstructed.ply, and the points beside
  // the doors for their leaves.
  JobResult res;
  InpaintSummary isum;
  stage("reconstruct.inpaint", [&] {
    DoorLeaves leaves(ops, occ, oo, all.offset());
    // Written as the points are made: the reconstructed cloud is about as large as the input,
    // so each point takes 16 bytes (float xyz, uchar label and source, ushort surface), not 24.
    const io::PlyColumn::Type surface_t = occ.surfaces.size() <= 65536 ? io::PlyColumn::u16 : io::PlyColumn::i32;
    io::write_ply_streamed((fs::path(out_dir) / "reconstructed.ply").string(), all.offset(),
                           {{"label", io::PlyColumn::u8}, {"surface", surface_t}, {"source", io::PlyColumn::u8}},
                           [&](io::PlyPointSink& out) {
                             const ReconstructRecords records{out.record_bytes(),
                                                              [&](const Vec3d& w, const float* v, char* o) { out.encode(w, v, o); },
                                                              [&](const char* r, std::size_t n) { out.add_records(r, n); }, out.float_xyz()};
                             reconstruct_surfaces(all, occ, opt.inpaint, isum, [&](const Vec3d& w, const float* v) { out.add(w, v); }, ctx, &spread,
                                                  [&](const PointChunk& c) { leaves.add(c); }, &records);
                           });
    leaves.apply(ops);
    res.artifacts.push_back("reconstructed.ply");
    spread = PointCloud();
    return 0;
  });

  link_doors(storey, doors, opt.room.max_wall_thickness);
  json jrooms = json::array();
  for (const RoomModel& room : storey.rooms) jrooms.push_back(to_json(room));
  auto surface_json = [&](std::size_t k) -> json& {
    for (std::size_t r = room_first.size(); r-- > 0;)
      if (k >= room_first[r]) return jrooms[r]["surfaces"][k - room_first[r]];
    return jrooms[0]["surfaces"][k];
  };
  stage("export.images", [&] {
    // Encoded while inpainting ran: what is left of it is waited for here.
    const double n = static_cast<double>(std::max<std::size_t>(1, occ.surfaces.size()));
    while (images.wait_for(std::chrono::milliseconds(50)) != std::future_status::ready) ctx.progress("export.images", 50 * images_done / n);
    images.get();
    for (std::size_t k = 0; k < occ.surfaces.size(); ++k) {
      ctx.progress("export.images", 50 + 50 * k / n);
      const SurfaceLabels& s = occ.surfaces[k];
      json& js = surface_json(k);
      js["grid"] = to_json(s.grid);
      js["labels_image"] = "surfaces/" + s.id + "_labels.png";
      js["depth_image"] = "surfaces/" + s.id + "_depth.png";
      js["labels"] = {{"occupied", s.occupied}, {"occluded", s.occluded}, {"empty", s.empty}, {"opening", s.opening}, {"unobserved", s.unobserved}};
      js["openings"] = json::array();
      for (auto& w : ops.walls)
        if (w.surface == s.id)
          for (auto& o : w.openings) {
            js["openings"].push_back(to_json(o));
            // A door between two rooms is found on both faces of its wall: one door, two holes.
            for (const RoomLink& l : storey.links)
              if (std::find(l.openings.begin(), l.openings.end(), o.id) != l.openings.end()) js["openings"].back()["connection"] = l.id;
          }
      res.artifacts.push_back(js["labels_image"]);
      res.artifacts.push_back(js["depth_image"]);
    }
    return 0;
  });
  json sig = json::object();
  for (auto& [id, v] : isum.sigma) sig[id] = v;
  const auto& off = all.offset();
  const FrameEstimate& fr = ing.frame;
  json frame_json = {{"leveled", fr.leveled}, {"up_found", fr.found}, {"up_in_input", fr.up}, {"tilt_deg", fr.tilt_deg},
                     {"floor_ceiling_m", fr.separation}, {"up_refined_deg", fr.refined_deg}, {"rotation", fr.rotation}, {"center", {off[0], off[1], off[2]}},
                     {"note", fr.leveled ? "coordinates are in the leveled frame: p = center + rotation · (p_input − center)" : "coordinates are in the input's frame"}};
  const CloudMeasures& me = ing.measures;
  res.model = {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"origin_offset", {off[0], off[1], off[2]}},
               {"frame", frame_json}, {"profile", jprofile},
               {"rooms", jrooms}, {"walls", walls_json(storey)}, {"connections", connections_json(storey)}, {"scanners", storey.scanners}, {"warnings", warnings},
               {"stats", {{"points_in", n_in}, {"points_used", cloud.size()}, {"scans", n_scans}, {"points_source", replayed ? "replayed" : "spilled"},
                          {"timings_s", timings}, {"cpu_s", cpu}, {"peak_rss_mb", peak_rss_mb()}, {"peak_rss_mb_by_stage", memory},
                          {"ingest", {{"spacing_m", me.spacing}, {"noise_m", me.noise}, {"neighbourhood_m", me.neighbourhood}, {"extent_m", me.extent},
                                      {"samples", me.samples}, {"seconds", ing.seconds}}},
                          {"planes", to_json(pr.summary)}, {"room", to_json(storey.summary)}, {"occlusion", to_json(occ.summary)}, {"openings", to_json(ops)},
                          {"inpaint", {{"measured_points", isum.measured}, {"filled_points", isum.filled}, {"surface_sigma_m", sig}, {"seconds", isum.seconds}}}}}};
  // The exports are made from model.json's content alone (the daemon can make them too).
  stage("export.plan", [&] {
    exporter::write_plan_png(res.model, (fs::path(out_dir) / "plan.png").string());
    return 0;
  });
  stage("export.glb", [&] {
    exporter::write_glb(res.model, (fs::path(out_dir) / "model.glb").string());
    return 0;
  });
  stage("export.obj", [&] {
    exporter::write_obj(res.model, (fs::path(out_dir) / "model.obj").string());
    return 0;
  });
  stage("export.ifc", [&] {
    exporter::write_ifc(res.model, (fs::path(out_dir) / "model.ifc").string(), opt.job_id, {opt.wall_thickness, opt.slab_thickness});
    return 0;
  });
  res.model["stats"]["timings_s"] = timings;
  res.model["stats"]["cpu_s"] = cpu;
  res.model["stats"]["peak_rss_mb_by_stage"] = memory;
  res.model["stats"]["peak_rss_mb"] = peak_rss_mb();
  write_text_atomic((fs::path(out_dir) / "model.json").string(), res.model.dump(1) + "\n");
  loaded.points.reset();  // the spill file goes first: the flush would write it back for nothing
  batch.commit();
  res.artifacts.insert(res.artifacts.begin(), {"model.json", "plan.png", "model.glb", "model.obj", "model.mtl", "model.ifc"});
  return res;
}

}  // namespace roomtrace
