#pragma once
#include <cstdint>
#include <cstdio>
#include <functional>

#include "pipeline/core/error.hpp"

// Runs a reader on the input as a FILE* in memory; only InputError may escape the reader.
inline int fuzz_stream(const std::uint8_t* data, std::size_t size, const std::function<void(std::FILE*)>& read) {
  if (size == 0) return 0;
  std::FILE* f = fmemopen(const_cast<std::uint8_t*>(data), size, "rb");
  if (!f) return 0;
  try {
    read(f);
  } catch (const roomtrace::InputError&) {
  }
  std::fclose(f);
  return 0;
}
