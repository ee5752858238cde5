#include "pipeline/io/readers.hpp"
#include "tests/fuzz/fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  roomtrace::io::ReadOptions o;
  return fuzz_stream(data, size, [&](std::FILE* f) { roomtrace::io::read_e57(f, "fuzz.e57", o); });
}
