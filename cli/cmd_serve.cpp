// roomtrace serve: the HTTP daemon (server/). Flags override ROOMTRACE_* variables, which
// override the config file.
#include <memory>

#include "cli/commands.hpp"
#include "server/http_server.hpp"

namespace roomtrace::cli {

Run add_serve(CLI::App& app) {
  struct Args {
    std::string config, listen, data;
    int workers = -1;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("serve", "Run the HTTP daemon (REST API over a durable job queue)");
  sub->add_option("--config", a->config, "server config JSON (see deploy/roomtrace.example.json)");
  sub->add_option("--listen", a->listen, "ADDR:PORT (port 0 picks a free one, logged)");
  sub->add_option("--data", a->data, "data folder (uploads, jobs, database)");
  sub->add_option("--workers", a->workers, "pipeline processes at once (0 = one per 2 cores)");
  return [a]() {
    server::ServerConfig c = server::load_config(a->config);
    if (!a->listen.empty()) c.listen = a->listen;
    if (!a->data.empty()) c.data_dir = a->data;
    if (a->workers >= 0) c.workers = a->workers;
    return server::serve(c);
  };
}

}  // namespace roomtrace::cli
