// roomtrace reconstruct: the whole job (pipeline/job) on local files, into OUT/.
#include <filesystem>
#include <iostream>
#include <memory>
#include <unistd.h>

#include "cli/commands.hpp"
#include "cli/inputs.hpp"
#include "cli/progress_bar.hpp"
#include "pipeline/job/job.hpp"

namespace roomtrace::cli {

Run add_reconstruct(CLI::App& app) {
  struct Args {
    InputArgs in;
    std::string out, config, method, profile;
    std::uint64_t seed = 0, memory_mb = 0;
    bool debug = false, spill = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("reconstruct", "Reconstruct the room(s) from scans and write the artifacts into OUT/");
  add_input_options(sub, a->in);
  sub->add_option("-o,--out", a->out, "output folder")->required();
  sub->add_option("--config", a->config,
                  "JSON options: {\"profile\", \"method\", \"seed\", \"voxel\": {...}, \"rht\": {...}, \"ransac\": {...}, \"room\": {...}, \"occlusion\": {...}}");
  sub->add_option("--profile", a->profile, "sensor profile: auto (default: picked from the measured point spacing and noise), laser, rgbd (RGB-D "
                  "reconstructions such as ScanNet) or sparse (merged clouds resampled to 5-7 cm)")
      ->check(CLI::IsMember({"auto", "laser", "rgbd", "sparse"}));
  sub->add_option("--method", a->method, "plane detection: rht or ransac (default rht)")->check(CLI::IsMember({"rht", "ransac"}));
  sub->add_option("--seed", a->seed, "random seed of every randomized stage (default 1)");
  sub->add_option("--memory-mb", a->memory_mb, "memory budget of the job in MiB: a job estimated to need more is refused before "
                  "the heavy work (README \"Memory budget\"); 0 = none (default; overrides the config's memory_mb)");
  sub->add_flag("--debug-images", a->debug, "write gray, edge, line and candidate images per wall into OUT/debug/");
  sub->add_flag("--spill", a->spill, "copy the points to OUT/points.spill.tmp even when the scans are binary and are re-read "
                "at each pass instead (scans that may change while the job runs)");
  return [a, sub]() {
    JobOptions o;
    if (!a->profile.empty()) apply_profile(a->profile, o);  // the config file's own keys override it
    if (!a->config.empty()) read_job_options(load_json_file(a->config), a->config, o);
    if (!a->method.empty()) o.method = a->method;
    o.debug_images = a->debug;
    o.spill_points = a->spill;
    o.job_id = std::filesystem::absolute(a->out).lexically_normal().filename().string();
    if (sub->count("--seed")) o.seed = a->seed, o.voxel.random_seed = o.rht.random_seed = o.ransac.random_seed = a->seed;
    if (sub->count("--memory-mb")) o.memory_mb = a->memory_mb, o.memory_option = "--memory-mb";
    const JobInputs in = job_inputs(a->in);
    // The input's points from the headers (what points/s counts); the job itself refuses bad headers.
    std::uint64_t points = 0;
    try {
      for (auto& c : count_job_inputs(in)) points += c.points;
    } catch (const std::exception&) {
    }
    ProgressBar bar("reconstruct: ", points, isatty(2));
    Context ctx;
    ctx.on_progress = [&](const std::string& stage, double pct) { bar(stage, pct); };
    JobResult r = [&] {
      try {
        return run_job(in, o, a->out, ctx);
      } catch (...) {
        bar.end_line();  // the error goes on a line of its own
        throw;
      }
    }();
    bar.end_line();
    for (auto& w : r.model["warnings"]) std::cerr << "reconstruct: warning: " << w.get<std::string>() << "\n";
    std::size_t surfaces = 0, openings = 0;
    for (const auto& room : r.model["rooms"])
      for (const auto& s : room["surfaces"]) ++surfaces, openings += s.value("openings", nlohmann::json::array()).size();
    std::cerr << "reconstruct: " << r.model["rooms"].size() << " room(s), " << surfaces << " surfaces, " << openings << " openings, "
              << r.model.value("connections", nlohmann::json::array()).size() << " door link(s) -> " << a->out << "/model.json, "
              << a->out << "/plan.png (" << r.artifacts.size() << " artifacts)\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
