#pragma once
// The scan inputs every pipeline subcommand takes: files and/or a manifest.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/job/job.hpp"

namespace roomtrace::cli {

struct InputArgs {
  std::vector<std::string> inputs;
  std::string manifest, format, columns;
};
void add_input_options(CLI::App* sub, InputArgs& a);
// The job's inputs: a folder among them is the scans.json it holds (what synth writes, how a
// scan set is usually kept); a folder without one, or two manifests, is an InputError.
JobInputs job_inputs(const InputArgs& a);
inline std::vector<io::Scan> load_inputs(const InputArgs& a) { return roomtrace::load_inputs(job_inputs(a)); }
using roomtrace::load_json_file;
using roomtrace::merge_scans;

}  // namespace roomtrace::cli
