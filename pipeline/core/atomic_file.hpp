#pragma once
// Artifacts are written under a temporary name, fsynced and renamed, so a reader (or a
// crash) never sees half a file.
#include <cstdio>
#include <functional>
#include <string>
#include <string_view>

namespace roomtrace {

// Calls write(FILE*) on "<path>.tmp-<pid>", then fsync + rename to path (+ fsync of the folder).
// Throws std::runtime_error naming the path on any failure; the temp file is removed.
void write_file_atomic(const std::string& path, const std::function<void(std::FILE*)>& write);
void write_text_atomic(const std::string& path, std::string_view text);

}  // namespace roomtrace
