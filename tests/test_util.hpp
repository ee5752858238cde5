#pragma once
// Helpers for the tests: a temp folder per test, file writers and the data folders.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

namespace rt_test {
namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info ? std::string(info->test_suite_name()) + "_" + info->name() : "rt";
    for (auto& c : name) if (c == '/') c = '_';
    static int counter = 0;
    path_ = fs::temp_directory_path() / ("roomtrace-" + name + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { std::error_code ec; fs::remove_all(path_, ec); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const fs::path& path() const { return path_; }
 private:
  fs::path path_;
};

inline std::string write(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

template <class T>
void put(std::string& s, T v, bool big_endian = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

inline std::string shared_data() {  // ROOMTRACE_SHARED_DATA in the environment overrides the build's path
  const char* e = std::getenv("ROOMTRACE_SHARED_DATA");
  return e ? e : ROOMTRACE_SHARED_DATA;
}
inline bool have_shared_data() { return fs::is_directory(shared_data()); }
#define RT_REQUIRE_SHARED_DATA()                                                         \
  if (!rt_test::have_shared_data())                                                      \
    GTEST_SKIP() << "../shared/data not present (" << rt_test::shared_data() << "); skipping real-data test"

}  // namespace rt_test
