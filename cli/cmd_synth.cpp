#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/synth/synth.hpp"

namespace roomtrace::cli {

Run add_synth(CLI::App& app) {
  auto o = std::make_shared<SynthOptions>();
  auto out = std::make_shared<std::string>();
  std::string names;
  for (auto& n : synth_presets()) names += (names.empty() ? "" : ", ") + n;
  CLI::App* sub = app.add_subcommand("synth", "Generate an interior, scan it with a simulated laser scanner, write scans and truth");
  sub->add_option("--preset", o->preset, "scene: " + names)->capture_default_str();
  sub->add_option("--seed", o->seed, "random seed (same seed, same files)")->capture_default_str();
  sub->add_option("--step", o->step_deg, "angular step of the scanner in degrees (0 = preset default: 0.2, large 0.05, storey 0.15)");
  sub->add_option("--noise", o->noise_sigma, "range noise sigma in metres")->capture_default_str();
  sub->add_option("--max-range", o->max_range, "scanner max range in metres")->capture_default_str();
  sub->add_option("--fov-min", o->fov_min_deg, "lowest elevation in degrees")->capture_default_str();
  sub->add_option("--fov-max", o->fov_max_deg, "highest elevation in degrees")->capture_default_str();
  sub->add_option("--cell", o->cell, "cell of the truth visibility grids in metres")->capture_default_str();
  sub->add_option("--rooms", o->rooms, "floor, heights: rooms in the row (default 3); corridor, storey: offices per side of the corridor (default 3, storey 5)");
  sub->add_flag("--intensity", o->intensity, "write a per-point intensity");
  sub->add_option("--format", o->format, "ply: scan_NNN.ply per scan; e57: one scans.e57 with every scan, its pose, spherical coordinates and invalid records")
      ->check(CLI::IsMember({"ply", "e57"}))->capture_default_str();
  sub->add_flag("--merged", o->merged, "write one merged cloud (merged.ply) as mapping systems deliver it: no origins, cropped to the rooms, "
                                       "resampled to --spacing, window panes recessed 5-20 cm behind the wall plane");
  sub->add_flag("--doors-to-ceiling", o->doors_to_ceiling, "every door's hole reaches the ceiling (no lintel over it)");
  sub->add_option("--spacing", o->spacing, "with --merged: resample spacing in metres")->capture_default_str();
  sub->add_option("--crop-margin", o->crop_margin, "with --merged: keep points this far outside the rooms, metres")->capture_default_str();
  sub->add_option("-o,--out", *out, "output folder")->required();
  return [o, out]() {
    bool known = false;
    for (auto& n : synth_presets()) known = known || n == o->preset;
    if (!known) {
      std::string names;
      for (auto& n : synth_presets()) names += (names.empty() ? "" : ", ") + n;
      throw OptionError("--preset '" + o->preset + "' is unknown; known presets: " + names);
    }
    SynthSummary s = run_synth(*o, *out);
    std::cerr << "synth: " << o->preset << " seed " << o->seed << ": " << s.points_per_scan.size() << " scan(s), "
              << s.points_total << " points in " << s.seconds << " s -> " << *out << "\n";
    nlohmann::json j = {{"preset", o->preset}, {"seed", o->seed}, {"points_per_scan", s.points_per_scan},
                        {"points_total", s.points_total}, {"seconds", s.seconds}, {"out", *out}};
    std::cout << j.dump(2) << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
