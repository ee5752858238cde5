#include "server/bundle.hpp"

#include <archive.h>
#include <archive_entry.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <vector>

#include "pipeline/core/error.hpp"

namespace roomtrace::server {
namespace fs = std::filesystem;

void extract_bundle(const std::string& path, const std::string& dest, std::uint64_t max_bytes, std::uint64_t max_entries) {
  std::unique_ptr<archive, int (*)(archive*)> a(archive_read_new(), archive_read_free);
  archive_read_support_format_tar(a.get());
  archive_read_support_format_zip(a.get());
  archive_read_support_filter_gzip(a.get());
  if (archive_read_open_filename(a.get(), path.c_str(), 1 << 16) != ARCHIVE_OK)
    throw InputError(std::string("bundle: not a .tar, .tar.gz or .zip archive: ") + archive_error_string(a.get()));
  fs::create_directories(dest);
  std::uint64_t total = 0, entries = 0;
  std::vector<char> buf(1 << 16);
  archive_entry* e = nullptr;
  for (;;) {
    const int rc = archive_read_next_header(a.get(), &e);
    if (rc == ARCHIVE_EOF) break;
    if (rc != ARCHIVE_OK && rc != ARCHIVE_WARN) throw InputError(std::string("bundle: ") + archive_error_string(a.get()));
    const char* raw = archive_entry_pathname(e);
    const std::string name = raw ? raw : "";
    if (++entries > max_entries) throw InputError("bundle: more than " + std::to_string(max_entries) + " entries");
    const fs::path p(name);
    if (name.empty() || p.is_absolute() || name[0] == '/' || name[0] == '\\')
      throw InputError("bundle: entry '" + name + "' has an absolute path");
    for (const auto& part : p)
      if (part == "..") throw InputError("bundle: entry '" + name + "' climbs out of the bundle ('..')");
    const auto type = archive_entry_filetype(e);
    if (type == AE_IFDIR) {
      fs::create_directories(fs::path(dest) / p);
      continue;
    }
    if (archive_entry_hardlink(e) || type == AE_IFLNK) throw InputError("bundle: entry '" + name + "' is a link; links are refused");
    if (type != AE_IFREG) throw InputError("bundle: entry '" + name + "' is not a regular file");
    if (archive_entry_size_is_set(e) && static_cast<std::uint64_t>(archive_entry_size(e)) > max_bytes)
      throw InputError("bundle: entry '" + name + "' is larger than the limit of " + std::to_string(max_bytes >> 20) + " MiB");
    const fs::path out = fs::path(dest) / p;
    fs::create_directories(out.parent_path());
    std::ofstream f(out, std::ios::binary);
    if (!f) throw InputError("bundle: cannot write entry '" + name + "'");
    for (;;) {
      const la_ssize_t n = archive_read_data(a.get(), buf.data(), buf.size());
      if (n == 0) break;
      if (n < 0) throw InputError("bundle: entry '" + name + "': " + archive_error_string(a.get()));
      total += static_cast<std::uint64_t>(n);
      if (total > max_bytes)
        throw InputError("bundle: expands past the limit of " + std::to_string(max_bytes >> 20) + " MiB (at entry '" + name + "')");
      f.write(buf.data(), n);
    }
  }
}

}  // namespace roomtrace::server
