#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "cli/inputs.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/io/manifest.hpp"

namespace roomtrace::cli {

Run add_info(CLI::App& app) {
  auto a = std::make_shared<InputArgs>();
  CLI::App* sub = app.add_subcommand("info", "Read scans and print their point counts, bounds, origins and attributes as JSON");
  add_input_options(sub, *a);
  return [a]() {
    if (a->inputs.empty() && a->manifest.empty()) throw InputError("info: give at least one INPUT file or --manifest");
    const JobInputs in = job_inputs(*a);
    a->inputs = in.files, a->manifest = in.manifest;
    std::unique_ptr<io::Manifest> m;
    if (!a->manifest.empty()) m = std::make_unique<io::Manifest>(io::load_manifest(a->manifest));
    io::ReadOptions ro;
    ro.format = a->format;
    ro.columns = a->columns;
    auto scans = io::read_inputs(a->inputs, m.get(), ro);
    nlohmann::json out = {{"scans", nlohmann::json::array()}};
    std::size_t total = 0;
    for (const auto& s : scans) {
      auto [lo, hi] = s.cloud.bounds();
      nlohmann::json attrs = nlohmann::json::array();
      for (const auto& at : s.cloud.attributes()) attrs.push_back(at.name);
      nlohmann::json j = {{"file", s.file},
                          {"format", s.format},
                          {"points", s.cloud.size()},
                          {"dropped_nonfinite", s.cloud.dropped_nonfinite},
                          {"bbox_min", lo},
                          {"bbox_max", hi},
                          {"origin", s.cloud.origin ? nlohmann::json(*s.cloud.origin) : nlohmann::json(nullptr)},
                          {"attributes", attrs}};
      if (s.format == "e57") {
        j["e57"] = {{"scan", s.e57_index}, {"name", s.e57_name}, {"guid", s.e57_guid}, {"fields", s.e57_fields},
                    {"pose", s.e57_pose}, {"dropped_invalid", s.dropped_invalid}};
      }
      if (!s.warnings.empty()) j["warnings"] = s.warnings;
      out["scans"].push_back(j);
      total += s.cloud.size();
    }
    out["points_total"] = total;
    std::cout << out.dump(2) << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
