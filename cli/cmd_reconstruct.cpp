// roomtrace reconstruct: io -> preprocess -> planes -> room, writing OUT/model.json.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "cli/inputs.hpp"
#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_fields.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/planes/planes_json.hpp"
#include "pipeline/preprocess/voxel.hpp"
#include "pipeline/room/room_json.hpp"

namespace roomtrace::cli {

Run add_reconstruct(CLI::App& app) {
  struct Args {
    InputArgs in;
    std::string out, config, method = "rht";
    std::uint64_t seed = 1;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("reconstruct", "Reconstruct the room(s) from scans and write OUT/model.json");
  add_input_options(sub, a->in);
  sub->add_option("-o,--out", a->out, "output folder")->required();
  sub->add_option("--config", a->config, "JSON options: {\"voxel\": {...}, \"rht\": {...}, \"ransac\": {...}, \"room\": {...}}");
  sub->add_option("--method", a->method, "plane detection: rht or ransac")->check(CLI::IsMember({"rht", "ransac"}))->capture_default_str();
  sub->add_option("--seed", a->seed, "random seed of every randomized stage")->capture_default_str();
  return [a]() {
    VoxelOptions vo;
    RhtOptions rht;
    RansacOptions ran;
    RoomOptions ro;
    vo.random_seed = rht.random_seed = ran.random_seed = a->seed;
    if (!a->config.empty()) {
      const nlohmann::json j = load_json_file(a->config);
      JsonFields root(j, a->config);
      root.object("voxel", [&](JsonFields& s) { s.get("voxel_size", vo.voxel_size).get("random_seed", vo.random_seed); })
          .object("rht", [&](JsonFields& s) { read_options(s, rht); })
          .object("ransac", [&](JsonFields& s) { read_options(s, ran); })
          .object("room", [&](JsonFields& s) { read_options(s, ro); })
          .finish();
    }
    // The whole job is validated before heavy work.
    vo.check();
    a->method == "rht" ? rht.check() : ran.check();
    ro.check();
    std::filesystem::create_directories(a->out);
    nlohmann::json timings = nlohmann::json::object();
    auto stage = [&](const char* name, auto&& fn) {
      std::cerr << "reconstruct: " << name << "...\n";
      const double t0 = now_seconds();
      auto r = fn();
      timings[name] = now_seconds() - t0;
      return r;
    };
    auto scans = stage("io", [&] { return load_inputs(a->in); });
    std::vector<std::string> warnings;
    std::vector<Vec3d> origins;
    for (auto& s : scans) {
      for (auto& w : s.warnings) warnings.push_back(w);
      if (s.cloud.origin) origins.push_back(*s.cloud.origin);
      else warnings.push_back(s.file + ": no scanner origin known");
    }
    PointCloud all = merge_scans(scans);
    const std::size_t n_in = all.size();
    PointCloud cloud = stage("preprocess.voxel", [&] { return voxel_reduce(all, vo); });
    PlanesResult pr = stage(a->method == "rht" ? "planes.rht" : "planes.ransac",
                            [&] { return a->method == "rht" ? detect_planes_rht(cloud, rht) : detect_planes_ransac(cloud, ran); });
    for (auto& w : pr.summary.warnings) warnings.push_back(w);
    RoomModel room = stage("room", [&] { return build_room(cloud, pr, origins, ro); });
    for (auto& w : room.summary.warnings) warnings.push_back(w);
    const auto& off = all.offset();
    nlohmann::json model = {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"origin_offset", {off[0], off[1], off[2]}},
                            {"rooms", {to_json(room)}}, {"warnings", warnings},
                            {"stats", {{"points_in", n_in}, {"points_used", cloud.size()}, {"scans", scans.size()},
                                       {"timings_s", timings}, {"peak_rss_mb", peak_rss_mb()},
                                       {"planes", to_json(pr.summary)}, {"room", to_json(room.summary)}}}};
    const std::string path = (std::filesystem::path(a->out) / "model.json").string();
    write_text_atomic(path, model.dump(1) + "\n");
    for (auto& w : warnings) std::cerr << "reconstruct: warning: " << w << "\n";
    std::cerr << "reconstruct: " << room.summary.walls << " walls, floor at " << room.floor_z << " m -> " << path << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
