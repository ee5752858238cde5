#include "cli/inputs.hpp"

#include <fstream>
#include <memory>

#include "pipeline/core/error.hpp"

namespace roomtrace::cli {

void add_input_options(CLI::App* sub, InputArgs& a) {
  sub->add_option("inputs", a.inputs, "scan files (PLY, XYZ/PTS/TXT, PCD, 3DTK .3d, LAS)");
  sub->add_option("--manifest", a.manifest, "scans.json tying scans to origins/poses");
  sub->add_option("--format", a.format, "force the format of the INPUT files (ply, xyz, pts, pcd, uos, xyz3dtk, las)");
  sub->add_option("--columns", a.columns, "text formats: column names, e.g. \"x y z r g b label instance\"");
}

std::vector<io::Scan> load_inputs(const InputArgs& a) {
  if (a.inputs.empty() && a.manifest.empty()) throw InputError("give at least one INPUT file or --manifest");
  std::unique_ptr<io::Manifest> m;
  if (!a.manifest.empty()) m = std::make_unique<io::Manifest>(io::load_manifest(a.manifest));
  io::ReadOptions ro;
  ro.format = a.format;
  ro.columns = a.columns;
  return io::read_inputs(a.inputs, m.get(), ro);
}

nlohmann::json load_json_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open");
  try {
    return nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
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

}  // namespace roomtrace::cli
