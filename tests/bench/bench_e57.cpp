// E57 decode throughput and memory, one core:
//   build/bin/bench_e57 write N DIR   writes DIR/bench_float.e57 (single-float cartesian) and
//                                     DIR/bench_spherical.e57 (scaled-integer range/azimuth/elevation,
//                                     invalid state, 16-bit scaled-integer intensity), N points each
//   build/bin/bench_e57 read FILE [runs=3]   reads FILE runs times; prints the median decode rate
//                                     and the peak RSS against 1.5 x the float xyz size + 50 MB.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/io/e57_writer.hpp"
#include "pipeline/io/readers.hpp"

using namespace roomtrace;

namespace {
// A scanner in a 10 x 8 x 3 m box room, in scan-line order, with range noise.
PointCloud room(std::size_t n, bool intensity) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  c.reserve(n);
  Attribute* in = intensity ? &c.attribute("intensity") : nullptr;
  if (in) in->data.reserve(n);
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0, 0.003f);
  const double ox = 4.2, oy = 3.1, oz = 1.5, hx = 10, hy = 8, hz = 3;
  const std::size_t cols = static_cast<std::size_t>(std::sqrt(n * 2.0)), rows = (n + cols - 1) / cols;
  for (std::size_t col = 0, k = 0; col < cols && k < n; ++col)
    for (std::size_t r = 0; r < rows && k < n; ++r, ++k) {
      const double az = 2 * M_PI * col / cols, el = -M_PI / 4 + (M_PI * 0.75) * r / rows;
      const double d[3] = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
      const double lo[3] = {-ox, -oy, -oz}, hi[3] = {hx - ox, hy - oy, hz - oz};
      double t = 1e9;
      for (int a = 0; a < 3; ++a) {
        if (d[a] > 1e-9) t = std::min(t, hi[a] / d[a]);
        if (d[a] < -1e-9) t = std::min(t, lo[a] / d[a]);
      }
      t += noise(rng);
      c.add_world(ox + t * d[0], oy + t * d[1], oz + t * d[2]);
      if (in) in->data.push_back(static_cast<float>(std::exp(-t / 20)));
    }
  c.origin = Vec3d{ox, oy, oz};
  return c;
}
}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "write" && argc > 3) {
    const std::size_t n = std::stoull(argv[2]);
    const std::string dir = argv[3];
    {
      PointCloud c = room(n, false);
      io::E57WriteScan w;
      w.cloud = &c, w.name = "float", w.pose = false;
      io::E57WriteOptions o;
      o.coords = io::E57WriteOptions::Coords::cartesian_float;
      io::write_e57(dir + "/bench_float.e57", {w}, o);
    }
    PointCloud c = room(n, true);
    io::E57WriteScan w;
    w.cloud = &c, w.name = "spherical", w.translation = *c.origin;
    io::write_e57(dir + "/bench_spherical.e57", {w});
    std::printf("wrote %zu points into %s/bench_float.e57 and bench_spherical.e57\n", n, dir.c_str());
    return 0;
  }
  if (mode == "read" && argc > 2) {
    const int runs = argc > 3 ? std::stoi(argv[3]) : 3;
    std::vector<double> t;
    std::size_t n = 0;
    for (int i = 0; i < runs; ++i) {
      const double t0 = now_seconds();
      auto scans = io::read_scans(argv[2]);
      t.push_back(now_seconds() - t0);
      n = 0;
      for (auto& s : scans) n += s.cloud.size();
    }
    std::sort(t.begin(), t.end());
    const double med = t[t.size() / 2], xyz_mb = n * 12.0 / 1048576.0;
    std::printf("%s: %zu points, median of %d: %.3f s, %.1f M points/s; peak RSS %.0f MB, budget 1.5 x xyz (%.0f MB) + 50 = %.0f MB\n",
                argv[2], n, runs, med, n / med / 1e6, peak_rss_mb(), xyz_mb, 1.5 * xyz_mb + 50);
    return 0;
  }
  std::fprintf(stderr, "usage: bench_e57 write N DIR | bench_e57 read FILE [runs]\n");
  return 2;
}
