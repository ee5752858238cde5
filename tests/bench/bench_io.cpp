// Reading and voxel reduction throughput:  build/bin/bench_io [points=10000000] [dir=/tmp]
// Writes a binary and an ASCII PLY of a scanned box room (streamed, so generation costs no
// memory), then times: raw fread of the file (the `cat > /dev/null` bound), binary PLY read,
// ASCII PLY read, voxel reduction. Prints points/s, medians of 3 runs, and peak RSS.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/io/readers.hpp"
#include "pipeline/preprocess/voxel.hpp"

using namespace roomtrace;

namespace {
// Points on the walls, floor and ceiling of a 10 x 8 x 3 m room, in scan-line order.
void generate(const std::string& path, std::size_t n, bool binary) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  std::fprintf(f, "ply\nformat %s 1.0\nelement vertex %zu\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
               binary ? "binary_little_endian" : "ascii", n);
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0, 0.003f);
  const double ox = 4.2, oy = 3.1, oz = 1.5, hx = 10, hy = 8, hz = 3;
  const std::size_t cols = static_cast<std::size_t>(std::sqrt(n * 2.0));
  const std::size_t rows = (n + cols - 1) / cols;
  std::size_t written = 0;
  for (std::size_t c = 0; c < cols && written < n; ++c) {
    double az = 2 * M_PI * c / cols;
    for (std::size_t r = 0; r < rows && written < n; ++r, ++written) {
      double el = -M_PI / 4 + (M_PI * 0.75) * r / rows;
      double d[3] = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
      double t = 1e9;
      double lo[3] = {0 - ox, 0 - oy, 0 - oz}, hi[3] = {hx - ox, hy - oy, hz - oz};
      for (int k = 0; k < 3; ++k) {
        if (d[k] > 1e-9) t = std::min(t, hi[k] / d[k]);
        if (d[k] < -1e-9) t = std::min(t, lo[k] / d[k]);
      }
      t += noise(rng);
      float p[3] = {static_cast<float>(ox + t * d[0]), static_cast<float>(oy + t * d[1]), static_cast<float>(oz + t * d[2])};
      if (binary) std::fwrite(p, 4, 3, f);
      else std::fprintf(f, "%.4f %.4f %.4f\n", p[0], p[1], p[2]);
    }
  }
  std::fclose(f);
}

template <class F>
double median_seconds(int reps, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    double t0 = now_seconds();
    f();
    t.push_back(now_seconds() - t0);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}
}  // namespace

int main(int argc, char** argv) {
  const std::size_t n = argc > 1 ? std::stoull(argv[1]) : 10000000;
  const std::string dir = argc > 2 ? argv[2] : "/tmp";
  const std::string bin = dir + "/roomtrace_bench.ply", asc = dir + "/roomtrace_bench_ascii.ply";
  const std::size_t n_ascii = std::min<std::size_t>(n, 2000000);
  generate(bin, n, true);
  generate(asc, n_ascii, false);
  std::printf("points: %zu binary, %zu ascii\n", n, n_ascii);

  double t_raw = median_seconds(3, [&] {
    std::FILE* f = std::fopen(bin.c_str(), "rb");
    std::vector<char> buf(4 << 20);
    while (std::fread(buf.data(), 1, buf.size(), f) > 0) {
    }
    std::fclose(f);
  });
  std::printf("raw fread (cat bound)  %8.3f s  %8.1f M points/s\n", t_raw, n / t_raw / 1e6);

  PointCloud cloud;
  double t_bin = median_seconds(3, [&] { cloud = PointCloud(); cloud = io::read_scan(bin).cloud; });
  std::printf("binary PLY read        %8.3f s  %8.1f M points/s  (%.1fx the raw read time)\n", t_bin, n / t_bin / 1e6, t_bin / t_raw);
  double rss_after_read = peak_rss_mb();

  double t_asc = median_seconds(3, [&] { io::read_scan(asc); });
  std::printf("ascii PLY read         %8.3f s  %8.1f M points/s\n", t_asc, n_ascii / t_asc / 1e6);

  VoxelOptions vo;
  vo.voxel_size = 0.02;
  std::size_t kept = 0;
  double t_vox = median_seconds(3, [&] { kept = voxel_select(cloud, vo).size(); });
  std::printf("voxel reduction 2 cm   %8.3f s  %8.1f M points/s  (%zu kept)\n", t_vox, n / t_vox / 1e6, kept);

  const double xyz_mb = n * 12.0 / 1048576.0;
  std::printf("peak RSS %.0f MB (after read %.0f MB); budget 1.5 x xyz (%.0f MB) + 50 MB = %.0f MB\n", peak_rss_mb(),
              rss_after_read, xyz_mb, 1.5 * xyz_mb + 50);
  std::remove(bin.c_str());
  std::remove(asc.c_str());
  return 0;
}
