#include <fstream>
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "cli/inputs.hpp"
#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_fields.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/planes/planes_json.hpp"
#include "pipeline/preprocess/voxel.hpp"

namespace roomtrace::cli {

Run add_planes(CLI::App& app) {
  struct Args {
    InputArgs in;
    std::string method = "rht", config, out, colored;
    double voxel = 0.02;
    std::uint64_t seed = 1;
    bool inliers = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("planes", "Detect planes (Randomized Hough Transform or RANSAC) and write planes.json");
  add_input_options(sub, a->in);
  sub->add_option("--method", a->method, "rht or ransac")->check(CLI::IsMember({"rht", "ransac"}))->capture_default_str();
  sub->add_option("--config", a->config, "JSON options: {\"voxel\": {...}, \"rht\": {...}, \"ransac\": {...}}");
  sub->add_option("--voxel", a->voxel, "voxel size of the reduction in metres (0 = none)")->capture_default_str();
  sub->add_option("--seed", a->seed, "random seed of the reduction and the detector")->capture_default_str();
  sub->add_flag("--inliers", a->inliers, "write each plane's inlier indices (into the reduced cloud)");
  sub->add_option("--colored-ply", a->colored, "write the reduced cloud with a per-point `plane` id (-1: none)");
  sub->add_option("-o,--out", a->out, "planes.json to write")->required();
  return [a]() {
    VoxelOptions vo;
    vo.voxel_size = a->voxel;
    vo.random_seed = a->seed;
    RhtOptions rht;
    RansacOptions ran;
    rht.random_seed = ran.random_seed = a->seed;
    if (!a->config.empty()) {
      const nlohmann::json j = load_json_file(a->config);
      JsonFields root(j, a->config);
      std::string pick;
      root.object("voxel", [&](JsonFields& s) { s.get("voxel_size", vo.voxel_size).get("random_seed", vo.random_seed).get("pick", pick); })
          .object("rht", [&](JsonFields& s) { read_options(s, rht); })
          .object("ransac", [&](JsonFields& s) { read_options(s, ran); })
          .finish();
      if (!pick.empty() && pick != "random" && pick != "centre") throw OptionError(a->config + ".voxel.pick: must be \"random\" or \"centre\"");
      if (pick == "centre") vo.pick = VoxelOptions::Pick::centre;
    }
    auto scans = load_inputs(a->in);
    PointCloud all = merge_scans(scans);
    const std::size_t n_in = all.size();
    PointCloud cloud = vo.voxel_size > 0 ? voxel_reduce(all, vo) : std::move(all);
    PlanesResult r = a->method == "rht" ? detect_planes_rht(cloud, rht) : detect_planes_ransac(cloud, ran);
    nlohmann::json j = {{"schema", "roomtrace.planes/1"}, {"units", "m"}, {"method", r.summary.method},
                        {"points_in", n_in}, {"points_used", cloud.size()}, {"summary", to_json(r.summary)},
                        {"options", a->method == "rht" ? to_json(rht) : to_json(ran)}, {"planes", nlohmann::json::array()}};
    for (std::size_t k = 0; k < r.planes.size(); ++k) {
      nlohmann::json p = to_json(r.planes[k], a->inliers);
      p["id"] = "P" + std::to_string(k + 1);
      j["planes"].push_back(p);
    }
    write_text_atomic(a->out, j.dump(1) + "\n");
    if (!a->colored.empty()) {
      Attribute& id = cloud.attribute("plane");
      std::fill(id.data.begin(), id.data.end(), -1.f);
      for (std::size_t k = 0; k < r.planes.size(); ++k)
        for (auto i : r.planes[k].inliers) id.data[i] = static_cast<float>(k);
      io::write_ply(a->colored, cloud);
    }
    for (auto& w : r.summary.warnings) std::cerr << "planes: warning: " << w << "\n";
    std::cerr << "planes: " << r.planes.size() << " planes; " << r.summary.brief() << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
