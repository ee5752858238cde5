#include "pipeline/io/byte_reader.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <algorithm>
#include <cstring>

#include "pipeline/core/error.hpp"

namespace roomtrace::io {

FilePtr open_input(const std::string& path) {
  struct stat st{};
  if (::stat(path.c_str(), &st) != 0) throw InputError(path + ": cannot open: " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw InputError(path + ": not a regular file");
  FilePtr f(std::fopen(path.c_str(), "rb"));
  if (!f) throw InputError(path + ": cannot open: " + std::strerror(errno));
  return f;
}

ByteReader::ByteReader(std::FILE* f, std::string name, std::size_t window)
    : f_(f), name_(std::move(name)), buf_(new char[window]), cap_(window) {}

std::size_t ByteReader::fill(std::size_t n) {
  if (available() >= n || eof_) return available();
  if (n > cap_) {  // grow (a long line, a big record batch)
    std::size_t cap = std::max(n, 2 * cap_);
    std::unique_ptr<char[]> b(new char[cap]);
    std::memcpy(b.get(), buf_.get() + pos_, end_ - pos_);
    buf_ = std::move(b);
    cap_ = cap;
    end_ -= pos_;
    pos_ = 0;
  } else if (pos_ > 0) {  // compact
    std::memmove(buf_.get(), buf_.get() + pos_, end_ - pos_);
    end_ -= pos_;
    pos_ = 0;
  }
  while (end_ < n && !eof_) {
    std::size_t got = std::fread(buf_.get() + end_, 1, cap_ - end_, f_);
    if (got == 0) {
      if (std::ferror(f_)) fail_at_byte(std::string("read error: ") + std::strerror(errno));
      eof_ = true;
    }
    end_ += got;
    read_ += got;
    if (on_read && got > 0) on_read(read_);
  }
  return available();
}

bool ByteReader::getline(std::string_view& out, std::size_t max_len) {
  std::size_t scanned = 0;
  for (;;) {
    const char* base = data();
    const void* nl = std::memchr(base + scanned, '\n', available() - scanned);
    if (nl) {
      std::size_t len = static_cast<const char*>(nl) - base;
      if (len > max_len) fail("line longer than " + std::to_string(max_len) + " bytes");
      out = std::string_view(base, len);
      if (!out.empty() && out.back() == '\r') out.remove_suffix(1);
      consume(len + 1);
      ++line_;
      return true;
    }
    scanned = available();
    if (scanned > max_len) {
      ++line_;
      fail("line longer than " + std::to_string(max_len) + " bytes");
    }
    if (eof_) {
      if (scanned == 0) return false;
      out = std::string_view(base, scanned);
      if (!out.empty() && out.back() == '\r') out.remove_suffix(1);
      consume(scanned);
      ++line_;
      return true;
    }
    fill(scanned + (64u << 10));
  }
}

std::optional<std::uint64_t> ByteReader::bytes_left() const {
  struct stat st{};
  const int fd = fileno(f_);
  if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  const std::uint64_t size = static_cast<std::uint64_t>(st.st_size);
  return size > consumed_ ? size - consumed_ : 0;
}

std::size_t ByteReader::reserve_hint(std::uint64_t claimed, std::size_t min_bytes) const {
  std::uint64_t cap = 1u << 20;  // unknown size: let the arrays grow
  if (auto left = bytes_left()) cap = *left / std::max<std::size_t>(1, min_bytes);
  return static_cast<std::size_t>(std::min(claimed, cap));
}

void ByteReader::fail(const std::string& what) const {
  throw InputError(name_ + ": line " + std::to_string(line_) + ": " + what);
}
void ByteReader::fail_at_byte(const std::string& what) const {
  throw InputError(name_ + ": byte " + std::to_string(consumed_) + ": " + what);
}

}  // namespace roomtrace::io
