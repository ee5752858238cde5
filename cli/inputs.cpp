#include "cli/inputs.hpp"

#include <fstream>
#include <memory>

#include "pipeline/core/error.hpp"

namespace roomtrace::cli {

void add_input_options(CLI::App* sub, InputArgs& a) {
  sub->add_option("inputs", a.inputs, "scan files (PLY, XYZ/PTS/TXT, PCD, 3DTK .3d, LAS, E57)");
  sub->add_option("--manifest", a.manifest, "scans.json tying scans to origins/poses");
  sub->add_option("--format", a.format, "force the format of the INPUT files (ply, xyz, pts, pcd, uos, xyz3dtk, las, e57)");
  sub->add_option("--columns", a.columns, "text formats: column names, e.g. \"x y z r g b label instance\"");
}

}  // namespace roomtrace::cli
