#include "pipeline/reconstruct/inpaint.hpp"
#include "pipeline/reconstruct/fill_depth.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include "pipeline/core/error.hpp"
#include "pipeline/core/sysinfo.hpp"

namespace roomtrace {

void InpaintOptions::check() const {
  if (method != "telea" && method != "ns") throw OptionError("inpaint.method = \"" + method + "\": must be telea or ns");
  if (!(radius > 0)) throw OptionError("inpaint.radius = " + std::to_string(radius) + ": must be positive");
  if (!(keep_band >= 0)) throw OptionError("inpaint.keep_band = " + std::to_string(keep_band) + ": must be >= 0");
  if (!(opening_margin >= 0)) throw OptionError("inpaint.opening_margin = " + std::to_string(opening_margin) + ": must be >= 0");
}

namespace {
float kind_label(const std::string& k) { return k == "floor" ? 0.f : k == "ceiling" ? 1.f : 2.f; }
}  // namespace

cv::Mat fill_depth(const cv::Mat& depth, const cv::Mat& mask, double radius_px, const std::string& method) {
  // OpenCV's inpaint keeps its narrow band in a sorted list: thousands of scattered small
  // holes (sampling gaps far from the scanner) make it quadratic — 3 s for a 600 x 350 image
  // 30 % speckled, minutes for a floor of a large hall. Cells within the radius of a
  // measured one take the mean of the measured cells in that window (what Telea weighs
  // too, for a plane's depth); only the cells deeper inside a hole, a few large blobs, go
  // to cv::inpaint, which is fast on those.
  const int r = std::max(1, static_cast<int>(std::lround(radius_px)));
  cv::Mat known, dist;
  cv::bitwise_not(mask, known);
  cv::distanceTransform(mask, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  cv::Mat d32, k32, sum, cnt;
  depth.convertTo(d32, CV_32F);
  known.convertTo(k32, CV_32F, 1.0 / 255);
  cv::Mat dk = d32.mul(k32);
  const cv::Size win(2 * r + 1, 2 * r + 1);
  cv::boxFilter(dk, sum, CV_32F, win, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  cv::boxFilter(k32, cnt, CV_32F, win, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  cv::Mat out = depth.clone(), deep(mask.size(), CV_8U, cv::Scalar(0));
  bool any_deep = false;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      if (!mask.at<std::uint8_t>(y, x)) continue;
      const float n = cnt.at<float>(y, x);
      if (dist.at<float>(y, x) <= r && n > 0.5f) {
        out.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(std::lround(sum.at<float>(y, x) / n));
      } else {
        deep.at<std::uint8_t>(y, x) = 255, any_deep = true;
      }
    }
  if (any_deep) {
    cv::Mat res;
    cv::inpaint(out, deep, res, radius_px, method == "ns" ? cv::INPAINT_NS : cv::INPAINT_TELEA);
    out = res;
  }
  return out;
}

PointCloud reconstruct_surfaces(const PointCloud& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                                const Context& ctx) {
  opt.check();
  const double t0 = now_seconds();
  const Vec3d off = full.offset();
  PointCloud out;
  out.set_offset(off);
  std::vector<float> lab, surf, src;
  auto add = [&](const Vec3d& world, float l, float s, float so) {
    out.add_world(world[0], world[1], world[2]);
    lab.push_back(l), surf.push_back(s), src.push_back(so);
  };
  std::mt19937_64 rng(opt.random_seed);
  for (std::size_t k = 0; k < occ.surfaces.size(); ++k) {
    ctx.check_cancel();
    const SurfaceLabels& s = occ.surfaces[k];
    const auto& g = s.grid;
    const int W = g.width, H = g.height;
    const double nn[3] = {s.normal[0], s.normal[1], s.normal[2]};
    const double dl = -(nn[0] * g.origin[0] + nn[1] * g.origin[1] + nn[2] * g.origin[2]);
    auto in_surface = [&](const Vec3d& p, std::uint8_t& lab) {
      const double q[3] = {p[0] - g.origin[0], p[1] - g.origin[1], p[2] - g.origin[2]};
      const double su = (q[0] * g.u[0] + q[1] * g.u[1] + q[2] * g.u[2]) / g.cell, sv = (q[0] * g.v[0] + q[1] * g.v[1] + q[2] * g.v[2]) / g.cell;
      if (su < 0 || sv < 0 || su >= W || sv >= H) return false;
      lab = s.labels.at(static_cast<int>(su), H - 1 - static_cast<int>(sv));
      return lab != static_cast<std::uint8_t>(CellLabel::none) && lab != static_cast<std::uint8_t>(CellLabel::opening);
    };
    // Spread of the measured surface: 1.4826 x the median absolute distance of the points
    // within 3 cm of the plane (the depth image keeps only each cell's nearest point, which
    // would understate it).
    std::vector<float> ds;
    const std::size_t step = std::max<std::size_t>(1, full.size() / 2000000);
    for (std::size_t i = 0; i < full.size(); i += step) {
      const Vec3d p = full.world(i);
      const double e = nn[0] * p[0] + nn[1] * p[1] + nn[2] * p[2] + dl;
      std::uint8_t l;
      if (std::fabs(e) < 0.03 && in_surface(p, l) && l == static_cast<std::uint8_t>(CellLabel::occupied)) ds.push_back(static_cast<float>(e));
    }
    double sigma = 0.003;
    if (ds.size() > 50) {
      std::nth_element(ds.begin(), ds.begin() + ds.size() / 2, ds.end());
      const float med = ds[ds.size() / 2];
      for (auto& v : ds) v = std::fabs(v - med);
      std::nth_element(ds.begin(), ds.begin() + ds.size() / 2, ds.end());
      sigma = std::max(1e-4, 1.4826 * ds[ds.size() / 2]);
    }
    sum.sigma.push_back({s.id, sigma});
    const double band = opt.keep_band > 0 ? opt.keep_band : std::max(0.01, 3 * sigma);
    // Measured points: near the plane, inside the surface, not in an opening, clutter gone.
    for (std::size_t i = 0; i < full.size(); ++i) {
      const Vec3d p = full.world(i);
      const double e = nn[0] * p[0] + nn[1] * p[1] + nn[2] * p[2] + dl;
      std::uint8_t l;
      if (std::fabs(e) > band || !in_surface(p, l)) continue;
      add(p, kind_label(s.kind), static_cast<float>(k), 0.f);
      ++sum.measured;
    }
    // Inpaint the occluded cells (and measured-but-empty gap cells) from the measured depth.
    // 16-bit depth (0.1 mm steps around 32768): OpenCV 4.6's float inpainting saturates.
    cv::Mat depth(H, W, CV_16U, cv::Scalar(32768)), mask(H, W, CV_8U, cv::Scalar(0));
    bool any = false;
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        const std::uint8_t l = s.labels.at(c, r);
        const float d = s.depth.at(c, r);
        const bool measured = l == static_cast<std::uint8_t>(CellLabel::occupied) && !std::isnan(d) && std::fabs(d) <= band;
        if (measured) depth.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(std::lround(32768 + d * 10000.0));
        if (l == static_cast<std::uint8_t>(CellLabel::occluded) || l == static_cast<std::uint8_t>(CellLabel::unobserved) ||
            (l == static_cast<std::uint8_t>(CellLabel::occupied) && !measured))
          mask.at<std::uint8_t>(r, c) = 255, any = true;
      }
    if (!any) continue;
    // Keep a margin around openings empty: their detected edge may be a cell or two inside
    // the true one, and a filled point there would stand in the opening.
    const int margin = static_cast<int>(std::ceil(opt.opening_margin / g.cell - 1e-9));
    if (margin > 0) {
      cv::Mat open(H, W, CV_8U, cv::Scalar(0));
      for (int r = 0; r < H; ++r)
        for (int c = 0; c < W; ++c) open.at<std::uint8_t>(r, c) = s.labels.at(c, r) == static_cast<std::uint8_t>(CellLabel::opening) ? 255 : 0;
      cv::dilate(open, open, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * margin + 1, 2 * margin + 1)));
      mask.setTo(0, open);
    }
    cv::Mat filled = fill_depth(depth, mask, std::max(1.0, opt.radius / g.cell), opt.method);
    std::normal_distribution<double> noise(0, sigma);
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        if (!mask.at<std::uint8_t>(r, c)) continue;
        // Only occluded cells are missing surface; a clutter cell (occupied off the plane) is too.
        const double d = std::clamp((filled.at<std::uint16_t>(r, c) - 32768.0) / 10000.0, -band, band) + noise(rng);
        const double uu = (c + 0.5) * g.cell, vv = (H - r - 0.5) * g.cell;
        Vec3d p;
        for (int i = 0; i < 3; ++i) p[i] = g.origin[i] + uu * g.u[i] + vv * g.v[i] + d * nn[i];
        add(p, kind_label(s.kind), static_cast<float>(k), 1.f);
        ++sum.filled;
      }
  }
  out.attribute("label").data = std::move(lab);
  out.attribute("surface").data = std::move(surf);
  out.attribute("source").data = std::move(src);
  sum.seconds = now_seconds() - t0;
  return out;
}

}  // namespace roomtrace
