#pragma once
// Artifacts are written under a temporary name, made durable and renamed, so a reader (or a
// crash) never sees half a file.
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

namespace roomtrace {

// Calls write(FILE*) on "<path>.tmp-<pid>", then fsync + rename to path (+ fsync of the folder);
// inside an ArtifactBatch's folder the sync and rename wait for the batch's commit().
// Throws std::runtime_error naming the path on any failure; the temp file is removed.
void write_file_atomic(const std::string& path, const std::function<void(std::FILE*)>& write);
void write_text_atomic(const std::string& path, std::string_view text);
// Publishes a complete file written elsewhere under the temp name tmp (fsync, rename, folder
// fsync), or hands it to the batch whose folder holds path.
void publish_file_atomic(const std::string& tmp, const std::string& path);

// A job's artifacts made durable together: each fsync costs a disk flush (7-9 ms under load,
// ~35 per job), so the files written under `dir` (any thread) stay under their temp names
// until commit() flushes them all at once (one syncfs), renames them and fsyncs each folder
// once. A crash before commit() leaves temp names only; destroyed uncommitted, it removes them.
class ArtifactBatch {
 public:
  explicit ArtifactBatch(const std::string& dir);
  ~ArtifactBatch();
  ArtifactBatch(const ArtifactBatch&) = delete;
  ArtifactBatch& operator=(const ArtifactBatch&) = delete;
  void commit();
  struct State;

 private:
  std::shared_ptr<State> s_;
};

}  // namespace roomtrace
