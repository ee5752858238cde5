#pragma once
// Single-channel 8- and 16-bit PNG images (label and depth images), written atomically, with
// libpng: OpenCV's codecs load GDAL and ~130 libraries, 0.1 CPU-s at every job process start.
#include <cstdint>
#include <string>
#include <vector>

namespace roomtrace {

template <class T>
struct Image {
  int width = 0, height = 0;
  std::vector<T> data;  // row-major, row 0 at the top
  Image() = default;
  Image(int w, int h, T fill = T{}) : width(w), height(h), data(static_cast<std::size_t>(w) * h, fill) {}
  T& at(int col, int row) { return data[static_cast<std::size_t>(row) * width + col]; }
  const T& at(int col, int row) const { return data[static_cast<std::size_t>(row) * width + col]; }
};

void write_png(const std::string& path, const Image<std::uint8_t>& img);
void write_png(const std::string& path, const Image<std::uint16_t>& img);
// Writes a 3-channel RGB image (for palettes and debugging); data is RGBRGB...
void write_png_rgb(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb);
// RGB rows (stride bytes apart) as PNG bytes, encoded for speed (zlib level 1, SUB filter).
std::string encode_png_rgb_fast(int width, int height, const std::uint8_t* rgb, std::size_t stride);
// Reads a single-channel PNG; throws InputError naming the file when it is not one.
Image<std::uint8_t> read_png_u8(const std::string& path);
// Reads an RGB (or gray, expanded) PNG as RGBRGB...; throws InputError naming the file.
std::vector<std::uint8_t> read_png_rgb(const std::string& path, int& width, int& height);
Image<std::uint16_t> read_png_u16(const std::string& path);

}  // namespace roomtrace
