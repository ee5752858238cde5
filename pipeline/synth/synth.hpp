#pragma once
// `roomtrace synth`: generated interiors scanned by a simulated terrestrial laser scanner,
// with the truth (room geometry, openings, per-cell visibility) to score the pipeline.
#include <cstdint>
#include <string>
#include <vector>

namespace roomtrace {

struct SynthOptions {
  std::string preset = "office";
  std::uint64_t seed = 1;
  double step_deg = 0;          // deg, angular step of the scanner; 0 = the preset's (0.2, large 0.05, storey 0.15)
  double noise_sigma = 0.003;   // m, Gaussian range noise
  double max_range = 60;        // m
  double fov_min_deg = -40;     // deg, lowest elevation seen (a disc under the scanner is never seen)
  double fov_max_deg = 60;      // deg, highest elevation seen
  double cell = 0.02;           // m, cell of the truth visibility grids
  double distance = 0.10;       // m, points within this of a surface count as the surface (as the pipeline's d)
  bool intensity = false;       // write a per-point intensity
  int rooms = 0;                // floor/heights: rooms in the row; corridor/storey: offices per side (0 = preset default)
  std::string format = "ply";   // ply: one PLY per scan; e57: every scan in DIR/scans.e57 (poses, spherical, invalid records)
  // A merged cloud as indoor mapping systems deliver it: every scan in DIR/merged.ply, no
  // origins, cropped to the rooms (nothing seen through doors and windows), resampled to
  // `spacing`, window glass returned by a pane recessed 5-20 cm behind the wall plane, open
  // door leaves swung into the room. The truth stays the scanned scene's.
  bool merged = false;
  bool doors_to_ceiling = false;  // every door's hole reaches the ceiling: no lintel over it (a doorway to the ceiling)
  double spacing = 0.06;        // m, merged: one point per cube of this edge (the one nearest its centre)
  double crop_margin = 0.25;    // m, merged: points farther than this outside every room are dropped
  void check() const;           // throws OptionError naming the field
};

struct SynthSummary {
  std::vector<std::size_t> points_per_scan;
  std::size_t points_total = 0;
  double seconds = 0;
};

const std::vector<std::string>& synth_presets();
// Writes DIR/scans.json, DIR/scan_NNN.ply (or DIR/scans.e57), DIR/truth.json and DIR/truth/*.png.
SynthSummary run_synth(const SynthOptions& opt, const std::string& dir);

}  // namespace roomtrace
