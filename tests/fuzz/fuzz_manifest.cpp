#include <unistd.h>

#include <string>

#include "pipeline/io/manifest.hpp"
#include "tests/fuzz/fuzz_common.hpp"

// The manifest parser reads a path; write the input to a private temp file.
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/roomtrace-fuzz-manifest-" + std::to_string(::getpid()) + ".json";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    roomtrace::io::load_manifest(path);
  } catch (const roomtrace::InputError&) {
  }
  return 0;
}
