// plan.png: the storey seen from above, drawn from model.json alone with OpenCV.
#include "export/plan.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/imageio/png.hpp"

namespace roomtrace::exporter {
using nlohmann::json;

void write_plan_png(const json& model, const std::string& path, int max_side) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  auto grow = [&](double x, double y) { x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y); };
  for (const auto& r : model["rooms"])
    for (const auto& p : r["polygon"]) grow(p[0].get<double>(), p[1].get<double>());
  const json scanners = model.value("scanners", json::array());
  for (const auto& s : scanners) grow(s[0].get<double>(), s[1].get<double>());
  if (x0 > x1) throw std::runtime_error("plan: the model has no room polygon");
  const double margin_m = 0.8;
  x0 -= margin_m, y0 -= margin_m, x1 += margin_m, y1 += margin_m;
  const double scale = max_side / std::max(x1 - x0, y1 - y0);  // px per m
  const int W = std::max(64, static_cast<int>(std::ceil((x1 - x0) * scale))), H = std::max(64, static_cast<int>(std::ceil((y1 - y0) * scale)) + 40);
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](double x, double y) { return cv::Point(static_cast<int>(std::lround((x - x0) * scale)), static_cast<int>(std::lround((y1 - y) * scale))); };
  // Pastel fills, one per room (BGR), cycling.
  static const cv::Scalar fills[] = {{235, 206, 180}, {180, 229, 199}, {176, 214, 246}, {219, 187, 232}, {170, 232, 240},
                                     {209, 209, 250}, {230, 230, 170}, {200, 200, 200}, {190, 240, 220}, {240, 200, 220}};
  int ri = 0;
  for (const auto& r : model["rooms"]) {
    std::vector<cv::Point> poly;
    for (const auto& p : r["polygon"]) poly.push_back(px(p[0].get<double>(), p[1].get<double>()));
    if (poly.size() < 3) continue;
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, fills[ri++ % 10], cv::LINE_AA);
  }
  // Walls: every room face as a dark line (shared walls drawn from both sides meet in one band).
  for (const auto& r : model["rooms"])
    for (const auto& s : r["surfaces"]) {
      if (s.value("kind", "") != "wall") continue;
      const auto& c = s["corners"];
      const cv::Point a = px(c[0][0], c[0][1]), b = px(c[3][0], c[3][1]);
      const int w = std::max(2, static_cast<int>(0.08 * scale));
      if (!s.value("unseen", false)) {
        cv::line(img, a, b, cv::Scalar(40, 40, 40), w, cv::LINE_AA);
        continue;
      }
      // No wall seen there (an open side the room was closed along): dashed and thin.
      const double len = std::hypot(b.x - a.x, b.y - a.y), dash = std::max(6.0, 0.15 * scale);
      for (double t = 0; t < len; t += 2 * dash) {
        const double t1 = std::min(len, t + dash);
        cv::line(img, a + (b - a) * (t / len), a + (b - a) * (t1 / len), cv::Scalar(110, 110, 110), std::max(1, w / 3), cv::LINE_AA);
      }
    }
  // Openings: windows blue, doors brown, as the stretch of wall they take.
  for (const auto& r : model["rooms"])
    for (const auto& s : r["surfaces"])
      for (const auto& o : s.value("openings", json::array())) {
        const auto& c = o["corners"];
        double ax = c[0][0], ay = c[0][1], bx = ax, by = ay, best = 0;
        for (const auto& p : c)
          for (const auto& q : c) {
            const double d = std::hypot(p[0].get<double>() - q[0].get<double>(), p[1].get<double>() - q[1].get<double>());
            if (d > best) best = d, ax = p[0], ay = p[1], bx = q[0], by = q[1];
          }
        const bool door = o.value("kind", "") == "door";
        cv::line(img, px(ax, ay), px(bx, by), door ? cv::Scalar(30, 90, 160) : cv::Scalar(220, 140, 0), std::max(3, static_cast<int>(0.12 * scale)),
                 cv::LINE_AA);
      }
  for (const auto& l : model.value("connections", json::array())) {
    const auto& a = l["at"];
    cv::circle(img, px(a[0], a[1]), std::max(3, static_cast<int>(0.12 * scale)), cv::Scalar(30, 90, 160), cv::FILLED, cv::LINE_AA);
  }
  for (const auto& s : scanners) {
    const cv::Point p = px(s[0], s[1]);
    cv::circle(img, p, std::max(4, static_cast<int>(0.1 * scale)), cv::Scalar(0, 0, 210), cv::FILLED, cv::LINE_AA);
  }
  // Names and areas at each polygon's area centroid.
  const double fs = std::clamp(scale / 60.0, 0.4, 1.0);
  for (const auto& r : model["rooms"]) {
    const auto& poly = r["polygon"];
    double a2 = 0, cx = 0, cy = 0;
    for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
      const double xi = poly[i][0], yi = poly[i][1], xj = poly[j][0], yj = poly[j][1], c = xj * yi - xi * yj;
      a2 += c, cx += (xj + xi) * c, cy += (yj + yi) * c;
    }
    if (std::fabs(a2) < 1e-9) continue;
    cx /= 3 * a2, cy /= 3 * a2;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.1f m2", std::fabs(a2) / 2);
    const std::string name = r.value("name", r.value("id", std::string("?")));
    const cv::Point p = px(cx, cy);
    int base = 0;
    const cv::Size t1 = cv::getTextSize(name, cv::FONT_HERSHEY_SIMPLEX, fs, 2, &base), t2 = cv::getTextSize(buf, cv::FONT_HERSHEY_SIMPLEX, fs * 0.8, 1, &base);
    cv::putText(img, name, p + cv::Point(-t1.width / 2, 0), cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(20, 20, 20), 2, cv::LINE_AA);
    cv::putText(img, buf, p + cv::Point(-t2.width / 2, t1.height + 6), cv::FONT_HERSHEY_SIMPLEX, fs * 0.8, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  // A 1 m (or 5 m) scale bar and the legend along the bottom.
  const double bar_m = (x1 - x0) > 25 ? 5 : 1;
  const cv::Point b0(12, H - 16), b1(12 + static_cast<int>(bar_m * scale), H - 16);
  cv::line(img, b0, b1, cv::Scalar(0, 0, 0), 3);
  cv::putText(img, bar_m == 5 ? "5 m" : "1 m", b1 + cv::Point(8, 5), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "walls: dark (dashed: none seen)  windows: blue  doors: brown  scanners: red", cv::Point(std::min(W - 10, b1.x + 60), H - 11),
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  cv::Mat rgb;
  cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
  write_text_atomic(path, encode_png_rgb_fast(rgb.cols, rgb.rows, rgb.data, rgb.step));
}

}  // namespace roomtrace::exporter
