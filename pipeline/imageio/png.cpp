#include "pipeline/imageio/png.hpp"

#include <png.h>
#include <zlib.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <memory>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"

namespace roomtrace {
namespace {

void append(png_structp p, png_bytep d, png_size_t n) { static_cast<std::string*>(png_get_io_ptr(p))->append(reinterpret_cast<const char*>(d), n); }

// The settings of OpenCV's PNG encoder, which wrote these files before (so they stay
// byte-identical): a given level with libpng's adaptive filters, or without one (plan.png)
// level 1, the SUB filter and zlib's RLE strategy.
bool encode(std::string& out, int width, int height, int channels, int bit_depth, const std::uint8_t* data, std::size_t stride, int level) {
  png_structp p = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!p) return false;
  png_infop info = png_create_info_struct(p);
  std::vector<png_bytep> rows(static_cast<std::size_t>(height));
  for (int r = 0; r < height; ++r) rows[static_cast<std::size_t>(r)] = const_cast<png_bytep>(data + stride * static_cast<std::size_t>(r));
  if (!info || setjmp(png_jmpbuf(p))) {
    png_destroy_write_struct(&p, &info);
    return false;
  }
  png_set_write_fn(p, &out, append, nullptr);
  if (level >= 0) {
    png_set_compression_level(p, level);
    png_set_compression_strategy(p, Z_DEFAULT_STRATEGY);
  } else {
    png_set_filter(p, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
    png_set_compression_level(p, Z_BEST_SPEED);
    png_set_compression_strategy(p, Z_RLE);
  }
  png_set_IHDR(p, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), bit_depth, channels == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(p, info);
  if (bit_depth == 16) png_set_swap(p);  // the rows are in host (little-endian) order
  png_write_image(p, rows.data());
  png_write_end(p, info);
  png_destroy_write_struct(&p, &info);
  return true;
}

void encode_and_write(const std::string& path, int width, int height, int channels, int bit_depth, const std::uint8_t* data, std::size_t stride, int level) {
  std::string buf;
  if (!encode(buf, width, height, channels, bit_depth, data, stride, level)) throw std::runtime_error(path + ": PNG encoding failed");
  write_text_atomic(path, buf);
}

// A decoded PNG: channels 1 (gray) or 3 (RGB), 8 or 16 bits, rows in host order.
struct Decoded {
  int width = 0, height = 0, channels = 0, bit_depth = 0;
  std::vector<std::uint8_t> data;
};
bool decode(const std::string& path, bool rgb, Decoded& d) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "rb"), std::fclose);
  if (!f) return false;
  png_structp p = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!p) return false;
  png_infop info = png_create_info_struct(p);
  if (!info || setjmp(png_jmpbuf(p))) {
    png_destroy_read_struct(&p, &info, nullptr);
    return false;
  }
  png_init_io(p, f.get());
  // rgb: any PNG as 8-bit RGB (palette expanded, alpha dropped); else as stored, gray of
  // 1-4 bits widened to 8.
  int t = PNG_TRANSFORM_EXPAND;
  if (rgb) t |= PNG_TRANSFORM_STRIP_16 | PNG_TRANSFORM_STRIP_ALPHA | PNG_TRANSFORM_GRAY_TO_RGB;
  else t |= PNG_TRANSFORM_SWAP_ENDIAN;
  png_read_png(p, info, t, nullptr);
  d.width = static_cast<int>(png_get_image_width(p, info)), d.height = static_cast<int>(png_get_image_height(p, info));
  d.channels = png_get_channels(p, info), d.bit_depth = png_get_bit_depth(p, info);
  const std::size_t row = png_get_rowbytes(p, info);
  png_bytepp rows = png_get_rows(p, info);
  d.data.resize(row * static_cast<std::size_t>(d.height));
  for (int r = 0; r < d.height; ++r) std::memcpy(&d.data[row * static_cast<std::size_t>(r)], rows[r], row);
  png_destroy_read_struct(&p, &info, nullptr);
  return true;
}

template <class T>
Image<T> read(const std::string& path) {
  Decoded d;
  if (!decode(path, false, d)) throw InputError(path + ": cannot read as PNG");
  constexpr int bits = sizeof(T) * 8;
  if (d.channels != 1 || d.bit_depth != bits) throw InputError(path + ": expected a single-channel " + std::to_string(bits) + "-bit image");
  Image<T> img(d.width, d.height);
  std::memcpy(img.data.data(), d.data.data(), img.data.size() * sizeof(T));
  return img;
}
}  // namespace

// A fixed level keeps files byte-identical across runs. 8-bit gray (debug and truth images):
// 6. 16-bit depth at 1; RGB (surface labels, debug overlays) as plan.png (level 1, SUB, RLE).
// On `large` zlib's share of the job's CPU drops from 5.3 % to 0.9 % (zlib ran beside
// the inpaint pass, which keeps both cores busy) for 11 % more bytes, the same pixels.
void write_png(const std::string& path, const Image<std::uint8_t>& img) {
  encode_and_write(path, img.width, img.height, 1, 8, img.data.data(), static_cast<std::size_t>(img.width), 6);
}
void write_png(const std::string& path, const Image<std::uint16_t>& img) {
  encode_and_write(path, img.width, img.height, 1, 16, reinterpret_cast<const std::uint8_t*>(img.data.data()), static_cast<std::size_t>(img.width) * 2, 1);
}
void write_png_rgb(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb) {
  encode_and_write(path, width, height, 3, 8, rgb.data(), static_cast<std::size_t>(width) * 3, -1);
}
std::string encode_png_rgb_fast(int width, int height, const std::uint8_t* rgb, std::size_t stride) {
  std::string buf;
  if (!encode(buf, width, height, 3, 8, rgb, stride, -1)) throw std::runtime_error("PNG encoding failed");
  return buf;
}
std::vector<std::uint8_t> read_png_rgb(const std::string& path, int& width, int& height) {
  Decoded d;
  if (!decode(path, true, d) || d.channels != 3) throw InputError(path + ": cannot read as PNG");
  width = d.width, height = d.height;
  return std::move(d.data);
}

Image<std::uint8_t> read_png_u8(const std::string& path) { return read<std::uint8_t>(path); }
Image<std::uint16_t> read_png_u16(const std::string& path) { return read<std::uint16_t>(path); }

}  // namespace roomtrace
