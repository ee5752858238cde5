#pragma once
// `roomtrace serve`: the HTTP API (Boost.Beast, async I/O threads) over the durable queue.
#include <string>
#include <vector>

#include "server/config.hpp"

namespace roomtrace::server {

// Runs until SIGTERM/SIGINT: stops accepting, stops running jobs (they go back to the queue)
// and returns 0. Logs "listening on http://ADDR:PORT" to stderr once bound.
int serve(const ServerConfig& cfg);

// Method and path template of every route (the OpenAPI document is checked against them).
std::vector<std::pair<std::string, std::string>> routes();

}  // namespace roomtrace::server
