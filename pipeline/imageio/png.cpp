#include "pipeline/imageio/png.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstring>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"

namespace roomtrace {
namespace {
void encode_and_write(const std::string& path, const cv::Mat& m) {
  std::vector<unsigned char> buf;
  // A fixed level keeps files byte-identical across runs. 6, not 9: on large's surface
  // images zlib takes 3.4x less time for 1.8 % more bytes (the depth images are most of it).
  if (!cv::imencode(".png", m, buf, {cv::IMWRITE_PNG_COMPRESSION, 6}))
    throw std::runtime_error(path + ": PNG encoding failed");
  write_text_atomic(path, std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
}
template <class T>
Image<T> read(const std::string& path, int depth) {
  cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (m.empty()) throw InputError(path + ": cannot read as PNG");
  if (m.channels() != 1 || m.depth() != depth)
    throw InputError(path + ": expected a single-channel " + std::string(depth == CV_8U ? "8" : "16") + "-bit image");
  Image<T> img(m.cols, m.rows);
  for (int r = 0; r < m.rows; ++r)
    std::memcpy(&img.at(0, r), m.ptr<T>(r), sizeof(T) * m.cols);
  return img;
}
}  // namespace

void write_png(const std::string& path, const Image<std::uint8_t>& img) {
  encode_and_write(path, cv::Mat(img.height, img.width, CV_8UC1, const_cast<std::uint8_t*>(img.data.data())));
}
void write_png(const std::string& path, const Image<std::uint16_t>& img) {
  encode_and_write(path, cv::Mat(img.height, img.width, CV_16UC1, const_cast<std::uint16_t*>(img.data.data())));
}
void write_png_rgb(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb) {
  cv::Mat m(height, width, CV_8UC3, const_cast<std::uint8_t*>(rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
  encode_and_write(path, bgr);
}
std::vector<std::uint8_t> read_png_rgb(const std::string& path, int& width, int& height) {
  cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
  if (m.empty()) throw InputError(path + ": cannot read as PNG");
  cv::Mat rgb;
  cv::cvtColor(m, rgb, cv::COLOR_BGR2RGB);
  width = rgb.cols, height = rgb.rows;
  std::vector<std::uint8_t> out(static_cast<std::size_t>(width) * height * 3);
  for (int r = 0; r < height; ++r) std::memcpy(&out[static_cast<std::size_t>(r) * width * 3], rgb.ptr<std::uint8_t>(r), width * 3);
  return out;
}

Image<std::uint8_t> read_png_u8(const std::string& path) { return read<std::uint8_t>(path, CV_8U); }
Image<std::uint16_t> read_png_u16(const std::string& path) { return read<std::uint16_t>(path, CV_16U); }

}  // namespace roomtrace
