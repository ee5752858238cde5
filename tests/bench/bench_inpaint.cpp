// Depth fill of the occlusion reconstruction: fill_depth against plain cv::inpaint on depth
// images with scattered sampling gaps (what far, grazing walls of a large hall give) and
// one large hole. Prints seconds (median of 3) and peak RSS.
//   bench_inpaint [sizes, e.g. 300x175,600x350,1200x700] [gap fraction 0.3] [plain up to N pixels, 250000]
#include <opencv2/photo.hpp>

#include <algorithm>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/reconstruct/fill_depth.hpp"

using namespace roomtrace;

int main(int argc, char** argv) {
  std::string sizes = argc > 1 ? argv[1] : "300x175,600x350,1200x700";
  const double frac = argc > 2 ? std::atof(argv[2]) : 0.3;
  const long plain_max = argc > 3 ? std::atol(argv[3]) : 250000;
  std::stringstream ss(sizes);
  std::string tok;
  std::printf("%-10s %8s %12s %12s %8s\n", "size", "masked", "fill_depth", "cv::inpaint", "ratio");
  while (std::getline(ss, tok, ',')) {
    int W = 0, H = 0;
    if (std::sscanf(tok.c_str(), "%dx%d", &W, &H) != 2) return 2;
    cv::Mat depth(H, W, CV_16U), mask(H, W, CV_8U, cv::Scalar(0));
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(0, 1);
    int masked = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        depth.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(32768 + (x % 40) - 20);
        const bool hole = x > W / 3 && x < W / 2 && y > H / 3 && y < 2 * H / 3;
        if (hole || u(rng) < frac) mask.at<std::uint8_t>(y, x) = 255, ++masked;
      }
    auto median3 = [](auto&& f) {
      std::vector<double> t;
      for (int k = 0; k < 3; ++k) {
        const double t0 = now_seconds();
        f();
        t.push_back(now_seconds() - t0);
      }
      std::sort(t.begin(), t.end());
      return t[1];
    };
    const double a = median3([&] { fill_depth(depth, mask, 3, "telea"); });
    double b = -1;
    if (static_cast<long>(W) * H <= plain_max) b = median3([&] {
        cv::Mat o;
        cv::inpaint(depth, mask, o, 3, cv::INPAINT_TELEA);
      });
    if (b >= 0) std::printf("%-10s %8d %10.3f s %10.3f s %7.1fx\n", tok.c_str(), masked, a, b, b / a);
    else std::printf("%-10s %8d %10.3f s %12s %8s\n", tok.c_str(), masked, a, "(skipped)", "");
  }
  std::printf("peak RSS %.0f MiB\n", peak_rss_mb());
  return 0;
}
