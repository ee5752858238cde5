#include "pipeline/job/job.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>

#include "export/exporters.hpp"
#include "export/plan.hpp"
#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_fields.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/occlusion/occlusion_json.hpp"
#include "pipeline/openings/openings_json.hpp"
#include "pipeline/planes/planes_json.hpp"
#include "pipeline/room/room_json.hpp"

namespace roomtrace {
namespace fs = std::filesystem;
using nlohmann::json;

void JobOptions::check() const {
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

void apply_profile(const std::string& name, JobOptions& o) {
  if (name == "laser") return;  // the defaults
  if (name != "rgbd") throw OptionError("profile = \"" + name + "\": must be laser or rgbd");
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
  root.get("method", o.method).get("seed", o.seed);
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

std::vector<io::Scan> load_inputs(const JobInputs& a) {
  if (a.files.empty() && a.manifest.empty()) throw InputError("give at least one INPUT file or --manifest");
  std::unique_ptr<io::Manifest> m;
  if (!a.manifest.empty()) m = std::make_unique<io::Manifest>(io::load_manifest(a.manifest));
  io::ReadOptions ro;
  ro.format = a.format;
  ro.columns = a.columns;
  return io::read_inputs(a.files, m.get(), ro);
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

JobResult run_job(const JobInputs& in, const JobOptions& opt, const std::string& out_dir, const Context& ctx) {
  opt.check();  // the whole job is validated before heavy work
  fs::create_directories(out_dir);
  json timings = json::object();
  auto stage = [&](const char* name, auto&& fn) {
    ctx.check_cancel();
    ctx.progress(name, 0);
    const double t0 = now_seconds();
    auto r = fn();
    timings[name] = now_seconds() - t0;
    ctx.progress(name, 100);
    return r;
  };
  auto scans = stage("io", [&] { return load_inputs(in); });
  std::vector<std::string> warnings;
  std::vector<Vec3d> origins;
  std::vector<std::optional<Vec3d>> scan_origins;
  for (auto& s : scans) {
    for (auto& w : s.warnings) warnings.push_back(w);
    scan_origins.push_back(s.cloud.origin);
    if (s.cloud.origin) origins.push_back(*s.cloud.origin);
    else warnings.push_back(s.file + ": no scanner origin known");
  }
  PointCloud all = merge_scans(scans);
  const std::size_t n_scans = scans.size();
  scans.clear();
  scans.shrink_to_fit();
  const std::size_t n_in = all.size();
  PointCloud cloud = stage("preprocess.voxel", [&] { return voxel_reduce(all, opt.voxel); });
  const bool rht = opt.method == "rht";
  PlanesResult pr = stage(rht ? "planes.rht" : "planes.ransac",
                          [&] { return rht ? detect_planes_rht(cloud, opt.rht) : detect_planes_ransac(cloud, opt.ransac); });
  for (auto& w : pr.summary.warnings) warnings.push_back(w);
  Storey storey = stage("room", [&] { return build_storey(cloud, pr, scan_origins, opt.room); });
  for (auto& w : storey.summary.warnings) warnings.push_back(w);
  // Every room's surfaces, labelled with every scanner (rays pass through doors), then its openings.
  OcclusionResult occ;
  OpeningsResult ops;
  std::vector<std::size_t> room_first;  // index of each room's first surface in occ.surfaces
  stage("occlusion.raytrace", [&] {
    for (const RoomModel& room : storey.rooms) {
      ctx.check_cancel();
      OcclusionResult r = label_occlusion(all, room, scan_origins, opt.occlusion, ctx);
      room_first.push_back(occ.surfaces.size());
      for (auto& s : r.surfaces) occ.surfaces.push_back(std::move(s));
      OcclusionSummary& a = occ.summary;
      a.cells += r.summary.cells, a.rays += r.summary.rays, a.voxel_steps += r.summary.voxel_steps;
      a.scanners = r.summary.scanners, a.origin_estimated = a.origin_estimated || r.summary.origin_estimated;
      a.seconds += r.summary.seconds, a.ray_seconds += r.summary.ray_seconds;
      for (auto& w : r.summary.warnings)
        // With several rooms a scanner in the next room is expected, not a mistake.
        if (storey.rooms.size() == 1 || w.find("outside the room outline") == std::string::npos)
          if (std::find(a.warnings.begin(), a.warnings.end(), w) == a.warnings.end()) a.warnings.push_back(w);
    }
    return 0;
  });
  for (auto& w : occ.summary.warnings) warnings.push_back(w);
  OpeningOptions oo = opt.openings;
  if (opt.debug_images && oo.debug_dir.empty()) oo.debug_dir = (fs::path(out_dir) / "debug").string();
  std::vector<DoorSeen> doors;
  stage("openings.svm", [&] {
    for (std::size_t r = 0; r < storey.rooms.size(); ++r) {
      OcclusionResult part;
      const std::size_t b = room_first[r], e = r + 1 < room_first.size() ? room_first[r + 1] : occ.surfaces.size();
      part.surfaces.assign(std::make_move_iterator(occ.surfaces.begin() + b), std::make_move_iterator(occ.surfaces.begin() + e));
      OpeningsResult o = detect_openings(part, storey.rooms[r], oo, ctx, &all);
      for (const WallOpenings& w : o.walls)
        for (const Opening& op : w.openings) {
          if (op.kind != "door") continue;
          for (const RoomSurface& s : storey.rooms[r].surfaces)
            if (s.id == w.surface) {
              DoorSeen d{storey.rooms[r].id, s.id, op.id, {0, 0, 0}, s.normal, op.width};
              for (auto& c : op.corners)
                for (int k = 0; k < 3; ++k) d.centre[k] += c[k] / op.corners.size();
              doors.push_back(d);
            }
        }
      std::move(part.surfaces.begin(), part.surfaces.end(), occ.surfaces.begin() + b);
      for (auto& w : o.walls) ops.walls.push_back(std::move(w));
      ops.summary.candidates += o.summary.candidates, ops.summary.accepted += o.summary.accepted, ops.summary.openings += o.summary.openings;
      ops.summary.model = o.summary.model, ops.summary.seconds += o.summary.seconds;
    }
    return 0;
  });

  link_doors(storey, doors, opt.room.max_wall_thickness);
  JobResult res;
  json jrooms = json::array();
  for (const RoomModel& room : storey.rooms) jrooms.push_back(to_json(room));
  auto surface_json = [&](std::size_t k) -> json& {
    for (std::size_t r = room_first.size(); r-- > 0;)
      if (k >= room_first[r]) return jrooms[r]["surfaces"][k - room_first[r]];
    return jrooms[0]["surfaces"][k];
  };
  stage("export.images", [&] {
    for (std::size_t k = 0; k < occ.surfaces.size(); ++k) {
      ctx.check_cancel();
      const SurfaceLabels& s = occ.surfaces[k];
      write_surface_images(s, (fs::path(out_dir) / "surfaces").string());
      json& js = surface_json(k);
      js["grid"] = to_json(s.grid);
      js["labels_image"] = "surfaces/" + s.id + "_labels.png";
      js["depth_image"] = "surfaces/" + s.id + "_depth.png";
      js["labels"] = {{"occupied", s.occupied}, {"occluded", s.occluded}, {"empty", s.empty}, {"opening", s.opening}, {"unobserved", s.unobserved}};
      js["openings"] = json::array();
      for (auto& w : ops.walls)
        if (w.surface == s.id)
          for (auto& o : w.openings) js["openings"].push_back(to_json(o));
      res.artifacts.push_back(js["labels_image"]);
      res.artifacts.push_back(js["depth_image"]);
    }
    return 0;
  });
  InpaintSummary isum;
  stage("reconstruct.inpaint", [&] {
    PointCloud rec = reconstruct_surfaces(all, occ, opt.inpaint, isum, ctx);
    io::write_ply((fs::path(out_dir) / "reconstructed.ply").string(), rec);
    res.artifacts.push_back("reconstructed.ply");
    return 0;
  });
  json sig = json::object();
  for (auto& [id, v] : isum.sigma) sig[id] = v;
  const auto& off = all.offset();
  res.model = {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"origin_offset", {off[0], off[1], off[2]}},
               {"rooms", jrooms}, {"walls", walls_json(storey)}, {"connections", connections_json(storey)}, {"scanners", storey.scanners}, {"warnings", warnings},
               {"stats", {{"points_in", n_in}, {"points_used", cloud.size()}, {"scans", n_scans},
                          {"timings_s", timings}, {"peak_rss_mb", peak_rss_mb()},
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
  write_text_atomic((fs::path(out_dir) / "model.json").string(), res.model.dump(1) + "\n");
  res.artifacts.insert(res.artifacts.begin(), {"model.json", "plan.png", "model.glb", "model.obj", "model.mtl", "model.ifc"});
  return res;
}

}  // namespace roomtrace
