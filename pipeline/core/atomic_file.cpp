#include "pipeline/core/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <set>
#include <stdexcept>
#include <utility>
#include <vector>

namespace roomtrace {
namespace fs = std::filesystem;

struct ArtifactBatch::State {
  fs::path root;
  std::mutex m;
  std::vector<std::pair<std::string, std::string>> files;  // temp, final
  bool done = false;
};

namespace {
std::mutex g_m;
std::vector<std::shared_ptr<ArtifactBatch::State>> g_batches;

fs::path normal(const std::string& p) {
  std::error_code ec;
  fs::path a = fs::absolute(p, ec);
  return (ec ? fs::path(p) : a).lexically_normal();
}
// The open batch whose folder holds path, if any.
std::shared_ptr<ArtifactBatch::State> batch_of(const std::string& path) {
  std::lock_guard<std::mutex> l(g_m);
  if (g_batches.empty()) return nullptr;
  const fs::path p = normal(path);
  for (auto& b : g_batches) {
    auto [bi, pi] = std::mismatch(b->root.begin(), b->root.end(), p.begin(), p.end());
    if (bi == b->root.end() || (bi->empty() && std::next(bi) == b->root.end())) return b;
  }
  return nullptr;
}
void fsync_dir(const std::string& dir) {
  int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}
void sync_path(const std::string& tmp, const std::string& path, bool data_only) {
  int fd = ::open(tmp.c_str(), O_RDONLY);
  if (fd < 0) throw std::runtime_error(path + ": cannot open for fsync: " + std::strerror(errno));
  const int r = data_only ? ::fdatasync(fd) : ::fsync(fd);
  const int e = errno;
  ::close(fd);
  if (r != 0) throw std::runtime_error(path + ": fsync failed: " + std::strerror(e));
}
void rename_or_throw(const std::string& tmp, const std::string& path) {
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    int e = errno;
    std::remove(tmp.c_str());
    throw std::runtime_error(path + ": rename failed: " + std::strerror(e));
  }
}
}  // namespace

void publish_file_atomic(const std::string& tmp, const std::string& path) {
  if (auto b = batch_of(path)) {
    std::lock_guard<std::mutex> l(b->m);
    for (auto& f : b->files)
      if (f.second == path) {
        if (f.first != tmp) std::remove(f.first.c_str());  // the newer write wins
        f.first = tmp;
        return;
      }
    b->files.emplace_back(tmp, path);
    return;
  }
  try {
    sync_path(tmp, path, false);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  rename_or_throw(tmp, path);
  fsync_dir(fs::path(path).parent_path().string());
}

void write_file_atomic(const std::string& path, const std::function<void(std::FILE*)>& write) {
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) throw std::runtime_error(path + ": cannot write: " + std::strerror(errno));
  auto fail = [&](const std::string& what) {
    std::fclose(f);
    std::remove(tmp.c_str());
    throw std::runtime_error(path + ": " + what);
  };
  try {
    write(f);
  } catch (const std::exception& e) {
    fail(e.what());
  }
  if (std::fflush(f) != 0 || std::ferror(f)) fail(std::string("write failed: ") + std::strerror(errno));
  if (auto b = batch_of(path)) {
    if (std::fclose(f) != 0) {
      std::remove(tmp.c_str());
      throw std::runtime_error(path + ": close failed: " + std::strerror(errno));
    }
    publish_file_atomic(tmp, path);
    return;
  }
  if (::fsync(fileno(f)) != 0) fail(std::string("fsync failed: ") + std::strerror(errno));
  std::fclose(f);
  rename_or_throw(tmp, path);
  fsync_dir(fs::path(path).parent_path().string());
}

void write_text_atomic(const std::string& path, std::string_view text) {
  write_file_atomic(path, [&](std::FILE* f) {
    if (std::fwrite(text.data(), 1, text.size(), f) != text.size()) throw std::runtime_error("short write");
  });
}

ArtifactBatch::ArtifactBatch(const std::string& dir) : s_(std::make_shared<State>()) {
  s_->root = normal(dir);
  std::lock_guard<std::mutex> l(g_m);
  g_batches.push_back(s_);
}

ArtifactBatch::~ArtifactBatch() {
  {
    std::lock_guard<std::mutex> l(g_m);
    g_batches.erase(std::remove(g_batches.begin(), g_batches.end(), s_), g_batches.end());
  }
  if (!s_->done)
    for (auto& f : s_->files) std::remove(f.first.c_str());
}

void ArtifactBatch::commit() {
  {
    std::lock_guard<std::mutex> l(g_m);  // later writes are published one by one
    g_batches.erase(std::remove(g_batches.begin(), g_batches.end(), s_), g_batches.end());
  }
  std::lock_guard<std::mutex> l(s_->m);
  if (s_->done) return;
  if (!s_->files.empty()) {
    // One flush for all: syncfs writes back every file of the folder's filesystem and, since
    // Linux 5.8, reports a write-back error as fdatasync would. Without it, one per file.
    bool synced = false;
#ifdef __linux__
    int fd = ::open(s_->root.c_str(), O_RDONLY | O_DIRECTORY);
    if (fd >= 0) {
      const int r = ::syncfs(fd);
      const int e = errno;
      ::close(fd);
      if (r == 0) synced = true;
      else if (e != ENOSYS) throw std::runtime_error(s_->root.string() + ": syncfs failed: " + std::strerror(e));
    }
#endif
    if (!synced)
      for (auto& f : s_->files) sync_path(f.first, f.second, true);
    std::set<std::string> dirs;
    for (auto& f : s_->files) {
      rename_or_throw(f.first, f.second);
      dirs.insert(fs::path(f.second).parent_path().string());
    }
    // Deepest first: a folder's own entry is in its parent.
    for (auto it = dirs.rbegin(); it != dirs.rend(); ++it) fsync_dir(*it);
  }
  s_->done = true;
}

}  // namespace roomtrace
