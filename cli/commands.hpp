#pragma once
// Each subcommand registers its options on the app and returns the function that runs it.
#include <CLI/CLI.hpp>
#include <functional>

namespace roomtrace::cli {
using Run = std::function<int()>;
Run add_info(CLI::App& app);
Run add_convert(CLI::App& app);
Run add_synth(CLI::App& app);
Run add_eval(CLI::App& app);
Run add_planes(CLI::App& app);
Run add_reconstruct(CLI::App& app);
Run add_run_job(CLI::App& app);
Run add_serve(CLI::App& app);
Run add_train(CLI::App& app);
}  // namespace roomtrace::cli
