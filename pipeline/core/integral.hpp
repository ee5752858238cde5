#pragma once
#include <algorithm>
#include <cstddef>
#include <vector>

namespace roomtrace {

// Summed-area table over a W x H grid: sum over [x0, x1) x [y0, y1) in O(1), clamped to the grid.
struct Integral {
  int W = 0, H = 0;
  std::vector<double> s;
  template <class F>
  void build(int w, int h, F&& value) {
    W = w, H = h;
    s.assign(static_cast<std::size_t>(w + 1) * (h + 1), 0.0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) at(x + 1, y + 1) = value(x, y) + at(x, y + 1) + at(x + 1, y) - at(x, y);
  }
  double& at(int x, int y) { return s[static_cast<std::size_t>(y) * (W + 1) + x]; }
  double get(int x, int y) const { return s[static_cast<std::size_t>(y) * (W + 1) + x]; }
  double sum(int x0, int y0, int x1, int y1) const {
    x0 = std::clamp(x0, 0, W), x1 = std::clamp(x1, 0, W), y0 = std::clamp(y0, 0, H), y1 = std::clamp(y1, 0, H);
    if (x1 <= x0 || y1 <= y0) return 0;
    return get(x1, y1) - get(x0, y1) - get(x1, y0) + get(x0, y0);
  }
};

}  // namespace roomtrace
