// roomtrace run-job DIR: one daemon job in its own process (started by the server's
// workers). Reads DIR/job.json ({"options": {...}}) and DIR/input/scans.json, writes into
// DIR/WORK (--work, default "work"; the daemon names each attempt's folder); reports on stdout, one line each: "progress STAGE PERCENT", then
// "artifacts [names]" or "error MESSAGE". Exit 0 ok, 1 bad input, 2 bad options, 3 cancelled.
// --threads N caps the pipeline's threads (the daemon's job_threads; 0 = all cores);
// --memory-mb N is the daemon's job_memory_mb, the job's memory budget; with --admission each
// memory estimate is sent ("memory MIB inputs|grid|surfaces") and the job waits for "go" on stdin.
#include <cmath>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <memory>
#include <new>

#include "cli/commands.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/job/progress.hpp"

namespace roomtrace::cli {
namespace {
std::atomic<bool> g_cancel{false};
extern "C" void on_term(int) { g_cancel = true; }
}  // namespace

Run add_run_job(CLI::App& app) {
  auto dir = std::make_shared<std::string>();
  auto work = std::make_shared<std::string>("work");
  auto threads = std::make_shared<int>(0);
  auto memory_mb = std::make_shared<std::uint64_t>(0);
  auto admission = std::make_shared<bool>(false);
  auto progress_ms = std::make_shared<int>(250);
  CLI::App* sub = app.add_subcommand("run-job", "Run one daemon job folder (used by `roomtrace serve`)");
  sub->group("");  // internal
  sub->add_option("dir", *dir, "job folder")->required();
  sub->add_option("--work", *work, "output folder inside DIR");
  sub->add_option("--threads", *threads, "threads of the pipeline's parallel stages (0 = all cores)")->check(CLI::NonNegativeNumber);
  sub->add_option("--memory-mb", *memory_mb, "the daemon's job_memory_mb: the job's memory budget when its options give none or a larger one");
  sub->add_option("--progress-interval-ms", *progress_ms, "the shortest time between two progress lines within a stage")->check(CLI::Range(1, 60000));
  sub->add_flag("--admission", *admission, "report each memory estimate on stdout and wait for a line on stdin before going on");
  return [dir, work, threads, memory_mb, admission, progress_ms]() {
    std::signal(SIGTERM, on_term);
    set_job_threads(*threads);
    namespace fs = std::filesystem;
    auto say = [](const std::string& line) { std::cout << line << "\n" << std::flush; };
    try {
      const fs::path d(*dir);
      const nlohmann::json job = load_json_file((d / "job.json").string());
      JobOptions o;
      read_job_options(job.value("options", nlohmann::json::object()), "options", o);
      // A job's inputs are hard links to its uploads, which nothing writes or removes, so
      // binary scans are replayed from them like the CLI's; E57 and text uploads spill.
      o.job_id = fs::absolute(d).filename().string();
      Context ctx;
      ctx.cancel = &g_cancel;
      // The daemon's limit is the job's budget too, so a job too large for it is refused up
      // front instead of killed at the limit; a smaller budget of the job's own stays.
      if (*memory_mb > 0 && (o.memory_mb == 0 || o.memory_mb > *memory_mb))
        o.memory_mb = *memory_mb, o.memory_option = "server config job_memory_mb";
      // The job's percent (job_percent), at most one line per --progress-interval-ms (4 a second by default) within a stage: the pipe is read by the
      // daemon's worker, which writes each to the store.
      std::mutex m;
      ProgressThrottle throttle(*progress_ms / 1000.0);
      ctx.on_progress = [&](const std::string& stage, double pct) {
        const double total = job_percent(stage, pct);
        std::lock_guard<std::mutex> l(m);
        if (!throttle.due(stage, pct, total)) return;
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.1f", total);
        say("progress " + stage + " " + buf);
      };
      // Under the daemon (--admission) each estimate is a request for that much of the
      // daemon's job_memory_mb: the job waits on stdin until the daemon answers, so jobs
      // side by side never plan past the daemon's total.
      MemoryHook on_memory;
      if (*admission)
        on_memory = [&](double mib, const std::string& what) {
          char buf[64];
          std::snprintf(buf, sizeof buf, "%.0f", std::ceil(mib));
          std::cerr << "roomtrace run-job: memory estimate (" << what << "): " << buf << " MiB\n" << std::flush;  // job.log
          say("memory " + std::string(buf) + " " + what);
          std::string reply;
          std::getline(std::cin, reply);  // "go"; EOF: the daemon stops this run (cancel, shutdown)
          ctx.check_cancel();
        };
      JobInputs in;
      in.manifest = (d / "input" / "scans.json").string();
      JobResult r = run_job(in, o, (d / *work).string(), ctx, on_memory);
      say("artifacts " + nlohmann::json(r.artifacts).dump());
      return 0;
    } catch (const Cancelled&) {
      say("error cancelled");
      return 3;
    } catch (const OptionError& e) {
      say(std::string("error ") + e.what());
      return 2;
    } catch (const std::bad_alloc&) {
      say("error out of memory");
      return 1;
    } catch (const std::exception& e) {
      std::string m = e.what();
      for (auto& c : m)
        if (c == '\n') c = ' ';
      say("error " + m);
      return 1;
    }
  };
}

}  // namespace roomtrace::cli
