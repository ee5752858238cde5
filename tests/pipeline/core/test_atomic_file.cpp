// The atomic writer alone and inside an ArtifactBatch: until commit() nothing is under its
// final name (a crash there leaves temp names only), after it everything is, and a batch
// dropped uncommitted leaves nothing.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include "pipeline/core/atomic_file.hpp"

namespace fs = std::filesystem;
using namespace roomtrace;

namespace {
fs::path fresh(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("rt_atomic_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d / "surfaces");
  return d;
}
std::string read(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
std::vector<std::string> names(const fs::path& d) {
  std::vector<std::string> v;
  for (auto& e : fs::recursive_directory_iterator(d))
    if (e.is_regular_file()) v.push_back(fs::relative(e.path(), d).string());
  std::sort(v.begin(), v.end());
  return v;
}
}  // namespace

TEST(AtomicFile, WithoutBatchPublishesAtOnce) {
  const fs::path d = fresh("plain");
  write_text_atomic((d / "a.json").string(), "{}\n");
  EXPECT_EQ(read(d / "a.json"), "{}\n");
  EXPECT_EQ(names(d), std::vector<std::string>{"a.json"});
  fs::remove_all(d);
}

TEST(AtomicFile, BatchPublishesOnlyAtCommit) {
  const fs::path d = fresh("batch"), other = fresh("other");
  {
    ArtifactBatch b(d.string());
    std::vector<std::thread> ts;  // the surface images are written from several threads
    for (int i = 0; i < 8; ++i)
      ts.emplace_back([&, i] { write_text_atomic((d / "surfaces" / (std::to_string(i) + ".png")).string(), std::string(1000 + i, 'x')); });
    for (auto& t : ts) t.join();
    write_text_atomic((d / "model.json").string(), "old");
    write_text_atomic((d / "model.json").string(), "new");  // the last write wins
    write_text_atomic((other / "x.txt").string(), "x");       // outside the batch's folder: at once
    EXPECT_EQ(read(other / "x.txt"), "x");
    EXPECT_FALSE(fs::exists(d / "model.json"));
    EXPECT_FALSE(fs::exists(d / "surfaces" / "0.png"));
    b.commit();
  }
  EXPECT_EQ(read(d / "model.json"), "new");
  const auto n = names(d);
  EXPECT_EQ(n.size(), 9u);
  for (auto& f : n) EXPECT_EQ(f.find(".tmp"), std::string::npos) << f;
  for (int i = 0; i < 8; ++i) EXPECT_EQ(fs::file_size(d / "surfaces" / (std::to_string(i) + ".png")), 1000u + i);
  fs::remove_all(d);
  fs::remove_all(other);
}

TEST(AtomicFile, BatchDroppedUncommittedLeavesNothing) {
  const fs::path d = fresh("drop");
  {
    ArtifactBatch b(d.string());
    write_text_atomic((d / "model.json").string(), "{}");
    write_text_atomic((d / "surfaces" / "s.png").string(), "png");
  }  // an exception on the way out of the job
  EXPECT_TRUE(names(d).empty());
  write_text_atomic((d / "later.json").string(), "{}");  // the batch is gone: at once again
  EXPECT_TRUE(fs::exists(d / "later.json"));
  fs::remove_all(d);
}

TEST(AtomicFile, CrashBeforeCommitLeavesNoFinalName) {
  const fs::path d = fresh("crash");
  const pid_t pid = ::fork();
  if (pid == 0) {
    ArtifactBatch b(d.string());
    write_text_atomic((d / "model.json").string(), "{}");
    write_text_atomic((d / "surfaces" / "s.png").string(), "png");
    ::_exit(0);  // killed between write and rename: no destructor runs
  }
  int st = 0;
  ASSERT_EQ(::waitpid(pid, &st, 0), pid);
  for (auto& f : names(d)) EXPECT_NE(f.find(".tmp-"), std::string::npos) << f << " is under its final name";
  EXPECT_EQ(names(d).size(), 2u);
  EXPECT_FALSE(fs::exists(d / "model.json"));
  fs::remove_all(d);
}
