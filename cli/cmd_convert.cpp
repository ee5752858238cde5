// roomtrace convert INPUT... -o OUT: every readable input as one file in the world frame,
// a binary PLY with a scan_id per point, or an E57 with one scan per input scan.
#include <filesystem>
#include <iostream>
#include <memory>
#include <set>

#include "cli/commands.hpp"
#include "cli/inputs.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/io/e57_writer.hpp"
#include "pipeline/io/ply_writer.hpp"

namespace roomtrace::cli {

Run add_convert(CLI::App& app) {
  struct Args {
    InputArgs in;
    std::string out, to, coords;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("convert", "Write every input scan into one binary PLY (world frame, attributes, scan_id) or one E57");
  add_input_options(sub, a->in);
  sub->add_option("-o,--out", a->out, "OUT.ply or OUT.e57")->required();
  sub->add_option("--to", a->to, "output format: ply or e57 (default: OUT's extension)")->check(CLI::IsMember({"ply", "e57"}));
  sub->add_option("--e57-coords", a->coords,
                  "E57 coordinates: spherical (scaled integers around each scan's origin), float or double cartesian "
                  "(default: spherical when every scan has an origin, else double)")
      ->check(CLI::IsMember({"spherical", "float", "double"}));
  return [a]() {
    std::string to = a->to;
    if (to.empty()) {
      const std::string ext = std::filesystem::path(a->out).extension().string();
      to = ext == ".e57" || ext == ".E57" ? "e57" : "ply";
    }
    if (a->in.inputs.empty() && a->in.manifest.empty()) throw InputError("convert: give at least one INPUT file or --manifest");
    auto scans = load_inputs(a->in);
    std::size_t total = 0;
    for (auto& s : scans) total += s.cloud.size();
    if (to == "ply") {
      PointCloud all = merge_scans(scans);
      io::write_ply(a->out, all);
    } else {
      io::E57WriteOptions wo;
      bool origins = true;
      for (auto& s : scans) origins = origins && s.cloud.origin.has_value();
      const std::string c = a->coords.empty() ? (origins ? "spherical" : "double") : a->coords;
      if (c == "spherical" && !origins) throw OptionError("--e57-coords spherical: every scan needs an origin (give one in a manifest)");
      wo.coords = c == "spherical" ? io::E57WriteOptions::Coords::spherical
                  : c == "float"   ? io::E57WriteOptions::Coords::cartesian_float
                                   : io::E57WriteOptions::Coords::cartesian_double;
      std::vector<io::E57WriteScan> ws;
      std::set<std::string> guids;  // a guid read from an input is kept unless another scan took it
      for (std::size_t k = 0; k < scans.size(); ++k) {
        io::E57WriteScan w;
        w.cloud = &scans[k].cloud;
        w.name = scans[k].e57_name.empty() ? std::filesystem::path(scans[k].file).filename().string() : scans[k].e57_name;
        if (!scans[k].e57_guid.empty() && guids.insert(scans[k].e57_guid).second) w.guid = scans[k].e57_guid;
        w.pose = scans[k].cloud.origin.has_value();
        if (w.pose) w.translation = *scans[k].cloud.origin;
        ws.push_back(w);
      }
      io::write_e57(a->out, ws, wo);
    }
    std::cerr << "convert: " << scans.size() << " scan(s), " << total << " points -> " << a->out << " (" << to << ")\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
