#pragma once
// The scan inputs every pipeline subcommand takes: files and/or a manifest.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/io/manifest.hpp"

namespace roomtrace::cli {

struct InputArgs {
  std::vector<std::string> inputs;
  std::string manifest, format, columns;
};
void add_input_options(CLI::App* sub, InputArgs& a);
// Reads every scan (one shared offset); throws InputError when nothing is given.
std::vector<io::Scan> load_inputs(const InputArgs& a);
// A JSON file (a --config); InputError naming the file when it cannot be read or parsed.
nlohmann::json load_json_file(const std::string& path);
// All scans in one cloud (attribute scan_id added), offsets shared.
PointCloud merge_scans(const std::vector<io::Scan>& scans);

}  // namespace roomtrace::cli
