#pragma once
// Buffered, bounded reading of a FILE*: the readers stream through a fixed window and
// never hold a whole file. Internal to pipeline/io.
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace roomtrace::io {

struct FileCloser {
  void operator()(std::FILE* f) const { if (f) std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;
// Opens a regular file for reading or throws InputError("<path>: <reason>").
FilePtr open_input(const std::string& path);

class ByteReader {
 public:
  ByteReader(std::FILE* f, std::string name, std::size_t window = 1u << 20);

  const std::string& name() const { return name_; }
  // Makes at least n bytes available at data() unless the file ends first; returns how many are.
  std::size_t fill(std::size_t n);
  const char* data() const { return buf_.get() + pos_; }
  std::size_t available() const { return end_ - pos_; }
  void consume(std::size_t n) { pos_ += n; consumed_ += n; }
  std::uint64_t offset() const { return consumed_; }  // bytes consumed so far
  std::uint64_t line() const { return line_; }
  // Bytes after the current position when the size is known (regular files), else none.
  std::optional<std::uint64_t> bytes_left() const;
  // A point count to reserve: the header's claim, capped by what the rest of the file can
  // hold at min_bytes per point, so a lying header cannot make us allocate gigabytes.
  std::size_t reserve_hint(std::uint64_t claimed, std::size_t min_bytes) const;        // 1-based number of the last line read

  // Reads one line (without "\n" / "\r\n"). False at end of file. Throws when a line is
  // longer than max_len, so a 2 GB "line" costs at most max_len bytes of memory.
  bool getline(std::string_view& out, std::size_t max_len);

  // Called with the bytes read from the file so far after each read (ReadOptions::on_bytes).
  std::function<void(std::uint64_t)> on_read;

  [[noreturn]] void fail(const std::string& what) const;       // "<name>: line N: what"
  [[noreturn]] void fail_at_byte(const std::string& what) const;  // "<name>: byte N: what"

 private:
  std::FILE* f_;
  std::string name_;
  std::unique_ptr<char[]> buf_;  // not zero-filled: only bytes read are looked at
  std::size_t cap_;
  std::size_t pos_ = 0, end_ = 0;
  std::uint64_t consumed_ = 0, line_ = 0, read_ = 0;
  bool eof_ = false;
};

}  // namespace roomtrace::io
