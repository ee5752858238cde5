#include "cli/inputs.hpp"

#include <filesystem>
#include <fstream>
#include <memory>

#include "pipeline/core/error.hpp"

namespace roomtrace::cli {

void add_input_options(CLI::App* sub, InputArgs& a) {
  sub->add_option("inputs", a.inputs, "scan files (PLY, XYZ/PTS/TXT, PCD, 3DTK .3d, LAS, E57), or a folder holding a scans.json manifest");
  sub->add_option("--manifest", a.manifest, "scans.json tying scans to origins/poses");
  sub->add_option("--format", a.format, "force the format of the INPUT files (ply, xyz, pts, pcd, uos, xyz3dtk, las, e57)");
  sub->add_option("--columns", a.columns, "text formats: column names, e.g. \"x y z r g b label instance\"");
}

JobInputs job_inputs(const InputArgs& a) {
  JobInputs in{{}, a.manifest, a.format, a.columns};
  for (const std::string& f : a.inputs) {
    std::error_code ec;
    if (!std::filesystem::is_directory(f, ec)) {
      in.files.push_back(f);
      continue;
    }
    const std::filesystem::path m = std::filesystem::path(f) / "scans.json";
    if (!std::filesystem::is_regular_file(m, ec))
      throw InputError(f + ": a folder without scans.json: give its scan files, or a manifest with --manifest");
    if (!in.manifest.empty()) throw InputError(f + ": a folder with scans.json, and already the manifest " + in.manifest + ": give one manifest");
    in.manifest = m.string();
  }
  return in;
}

}  // namespace roomtrace::cli
