#pragma once
// Unpacks a job bundle (.tar, .tar.gz or .zip, libarchive) into a folder, refusing what
// could escape it or blow it up: absolute paths, "..", links, devices, too many entries,
// and more bytes than the cap (counted while writing, not trusted from the headers).
#include <cstdint>
#include <string>

namespace roomtrace::server {

// Throws InputError naming the entry and the rule.
void extract_bundle(const std::string& archive, const std::string& dest, std::uint64_t max_bytes, std::uint64_t max_entries);

}  // namespace roomtrace::server
