#pragma once
// The dashboard's files, embedded at build time by roomtrace_ui_embed (server/CMakeLists.txt).
#include <string_view>
#include <vector>

namespace roomtrace::server {

struct UiAsset {
  std::string_view url, content_type, body, gzip;  // gzip empty where it would not help
  std::string_view etag;                           // quoted, from the content
  bool immutable;                                  // a versioned path: cached for a year
};

const std::vector<UiAsset>& ui_assets();

}  // namespace roomtrace::server
