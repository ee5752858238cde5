// roomtrace: laser scans of building interiors → room models.
#include <malloc.h>

#include <iostream>
#include <map>

#include "cli/commands.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/room/room.hpp"

int main(int argc, char** argv) {
  // Keep freed memory in the heap: the stages allocate and free large arrays per candidate,
  // and fresh mmap'd pages cost a page fault each (a fifth of plane detection on a VM).
  // Point-scale arrays (64 MB and up: a few million points) are mapped on their own, so
  // freeing them returns the memory; the job trims the heap after each stage.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 1024 << 20);
  CLI::App app{"roomtrace: reconstructs building interiors (walls, floor, ceiling, openings) from registered laser scans"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "roomtrace 0.1.0");
  std::map<CLI::App*, roomtrace::cli::Run> runs;
  auto reg = [&](roomtrace::cli::Run (*add)(CLI::App&)) {
    roomtrace::cli::Run r = add(app);
    runs[app.get_subcommands({}).back()] = std::move(r);
  };
  reg(roomtrace::cli::add_info);
  reg(roomtrace::cli::add_convert);
  reg(roomtrace::cli::add_synth);
  reg(roomtrace::cli::add_eval);
  reg(roomtrace::cli::add_planes);
  reg(roomtrace::cli::add_reconstruct);
  reg(roomtrace::cli::add_run_job);
  reg(roomtrace::cli::add_serve);
  reg(roomtrace::cli::add_train);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (auto* sub : app.get_subcommands())
      if (runs.count(sub)) return runs[sub]();
  } catch (const roomtrace::InputError& e) {
    std::cerr << "roomtrace: error: " << e.what() << "\n";
    return 1;
  } catch (const roomtrace::RoomError& e) {
    std::cerr << "roomtrace: error: " << e.what() << "\n";
    return 1;
  } catch (const roomtrace::OptionError& e) {
    std::cerr << "roomtrace: invalid option: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "roomtrace: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
