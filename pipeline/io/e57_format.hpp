#pragma once
// ASTM E2807 (E57) binary layout shared by the reader and the writer (internal to pipeline/io).
#include <cstddef>
#include <cstdint>

namespace roomtrace::io::e57 {

constexpr std::uint64_t kPage = 1024;     // physical page: 1020 logical bytes + CRC-32C
constexpr std::uint64_t kLogical = 1020;
constexpr std::size_t kHeaderSize = 48;   // signature, version, length, xml offset/length, page size
constexpr std::size_t kSectionHeader = 32;  // compressed-vector section header
constexpr std::size_t kMaxPacket = 65536;
constexpr const char* kNamespace = "http://www.astm.org/COMMIT/E57/2010-e57-v1.0";

std::uint32_t crc32c(const void* data, std::size_t n);

inline std::uint64_t to_logical(std::uint64_t phys) { return phys / kPage * kLogical + phys % kPage; }
inline std::uint64_t to_physical(std::uint64_t logical) { return logical / kLogical * kPage + logical % kLogical; }

// Bits a value in [min, max] takes in a bytestream (0 when min == max).
inline int bits_for_range(std::int64_t min, std::int64_t max) {
  const std::uint64_t r = static_cast<std::uint64_t>(max) - static_cast<std::uint64_t>(min);
  return r == 0 ? 0 : 64 - __builtin_clzll(r);
}

}  // namespace roomtrace::io::e57
