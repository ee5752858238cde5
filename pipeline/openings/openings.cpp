#include "pipeline/openings/openings.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ml.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>
#include <numeric>

#include "pipeline/core/error.hpp"
#include "pipeline/core/integral.hpp"
#include "pipeline/core/parallel.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/imageio/png.hpp"

namespace roomtrace {

const std::string& builtin_opening_model();  // embedded models/openings_svm.yml

void OpeningOptions::check() const {
  auto bad = [](const char* f, double v, const char* rule) {
    throw OptionError(std::string("openings.") + f + " = " + std::to_string(v) + ": " + rule);
  };
  if (!(min_width > 0)) bad("min_width", min_width, "must be positive");
  if (!(max_width > min_width)) bad("max_width", max_width, "must be larger than min_width");
  if (!(min_height > 0)) bad("min_height", min_height, "must be positive");
  if (!(max_height > min_height)) bad("max_height", max_height, "must be larger than min_height");
  if (!(min_area >= 0)) bad("min_area", min_area, "must be >= 0");
  if (!(line_angle_deg > 0 && line_angle_deg < 45)) bad("line_angle_deg", line_angle_deg, "must be in (0, 45)");
  if (!(min_line > 0)) bad("min_line", min_line, "must be positive");
  if (!(line_gap >= 0)) bad("line_gap", line_gap, "must be >= 0");
  if (!(min_side_support >= 0 && min_side_support <= 1)) bad("min_side_support", min_side_support, "must be in [0, 1]");
  if (!(door_floor_tolerance >= 0)) bad("door_floor_tolerance", door_floor_tolerance, "must be >= 0");
  if (!(recess > 0)) bad("recess", recess, "must be positive");
  if (!(reveal > 0) || reveal > recess) bad("reveal", reveal, "must be positive and at most recess");
  if (!(pier > 0)) bad("pier", pier, "must be positive");
  if (!(door_hidden_width >= 0)) bad("door_hidden_width", door_hidden_width, "must be zero or positive");
  if (!(min_head >= 0)) bad("min_head", min_head, "must be zero or positive");
  if (!(door_min_height >= 0)) bad("door_min_height", door_min_height, "must be zero or positive");
  if (!(shadow_cover > 0 && shadow_cover <= 1)) bad("shadow_cover", shadow_cover, "must be in (0, 1]");
  if (!(sieve_cols > 0 && sieve_cols <= 1)) bad("sieve_cols", sieve_cols, "must be in (0, 1]");
  if (!(sieve_rows > 0 && sieve_rows <= 1)) bad("sieve_rows", sieve_rows, "must be in (0, 1]");
  if (!(leaf_coverage > 0 && leaf_coverage <= 1)) bad("leaf_coverage", leaf_coverage, "must be in (0, 1]");
  if (max_positions < 2) bad("max_positions", max_positions, "must be at least 2");
  if (max_candidates < 1) bad("max_candidates", max_candidates, "must be at least 1");
}

namespace {

const auto kOcc = static_cast<std::uint8_t>(CellLabel::occupied);
const auto kOccl = static_cast<std::uint8_t>(CellLabel::occluded);
const auto kEmpty = static_cast<std::uint8_t>(CellLabel::empty);
const auto kOpening = static_cast<std::uint8_t>(CellLabel::opening);
// What an empty cell that is no opening becomes: missing data, hidden from a known origin or
// unobserved when none is known (nobody's ray says it is hidden).
std::uint8_t missing_label(const SurfaceLabels& s) { return s.blocked.data.empty() ? kOccl : static_cast<std::uint8_t>(CellLabel::unobserved); }

struct WallImages {
  int W = 0, H = 0;
  double cell = 0.02;
  std::vector<std::uint8_t> lab;  // bottom-up
  std::vector<float> depth;       // bottom-up, NaN where no point
  cv::Mat gray;                   // top-down: the 8-bit depth/label image the edges come from
  cv::Mat edges;                  // top-down (image convention), 0/255
  cv::Mat edges_v, edges_h;       // the edge pixels whose gradient is mostly along x (vertical lines) / y
  bool no_origin = false;         // seen from no known origin (a merged or RGB-D cloud): labels from a virtual viewpoint
  // occupied, occluded, empty, "opening-like" (empty or recessed), wall, measured wall cells
  // (not sampling gaps) and their depth, depth moments, edges
  Integral occ, occl, emp, open_like, wall, mwall, mwz, n, sx, sy, sz, sxx, syy, sxy, sxz, syz, szz, ecol, erow;
};

std::uint8_t lab_at(const WallImages& w, int x, int y) { return w.lab[static_cast<std::size_t>(y) * w.W + x]; }
float depth_at(const WallImages& w, int x, int y) { return w.depth[static_cast<std::size_t>(y) * w.W + x]; }

// The labels the features read: a cell recessed deeper than opt.recess (a pane, a leaf
// set back) is empty-like, not wall; with no origin known, an unobserved cell is empty-like
// where the virtual viewpoint's ray reached it and occluded where something stood before it.
WallImages prepare(const SurfaceLabels& s, const OpeningOptions& opt) {
  WallImages w;
  w.W = s.labels.width, w.H = s.labels.height, w.cell = s.grid.cell;
  w.lab.resize(static_cast<std::size_t>(w.W) * w.H);
  w.depth.resize(w.lab.size());
  const bool has_blocked = s.blocked.width == w.W && s.blocked.height == w.H;
  w.no_origin = has_blocked;
  const auto unobs = static_cast<std::uint8_t>(CellLabel::unobserved);
  for (int y = 0; y < w.H; ++y)
    for (int x = 0; x < w.W; ++x) {
      w.lab[static_cast<std::size_t>(y) * w.W + x] = s.labels.at(x, w.H - 1 - y);
      w.depth[static_cast<std::size_t>(y) * w.W + x] = s.depth.at(x, w.H - 1 - y);
    }
  // Sampling gaps filled as occupied (no depth of their own) take the depth of the measured
  // cells around them: a pane sampled every 6 cm is a pane, a wall a wall, not a sieve.
  Integral nd, sd;
  nd.build(w.W, w.H, [&](int x, int y) { return lab_at(w, x, y) == kOcc && !std::isnan(depth_at(w, x, y)) ? 1.0 : 0.0; });
  sd.build(w.W, w.H, [&](int x, int y) { return lab_at(w, x, y) == kOcc && !std::isnan(depth_at(w, x, y)) ? depth_at(w, x, y) : 0.0; });
  std::vector<std::uint8_t> eff(w.lab.size()), measured(w.lab.size());
  for (std::size_t i = 0; i < w.lab.size(); ++i) measured[i] = w.lab[i] == kOcc && !std::isnan(w.depth[i]);
  for (int y = 0; y < w.H; ++y)
    for (int x = 0; x < w.W; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w.W + x;
      std::uint8_t l = w.lab[i];
      float d = w.depth[i];
      if (l == kOcc && std::isnan(d)) {
        const double k = nd.sum(x - 3, y - 3, x + 4, y + 4);
        if (k > 0) w.depth[i] = d = static_cast<float>(sd.sum(x - 3, y - 3, x + 4, y + 4) / k);  // wall, pane or leaf alike
      }
      if (l == kOcc && d < -opt.recess) l = kEmpty;
      else if (l == unobs) l = has_blocked && s.blocked.at(x, w.H - 1 - y) ? kOccl : kEmpty;
      eff[i] = l;
    }
  // No origin known (points filed at their normal's foot): cells between `reveal` and
  // `recess` deep go with their neighbours, recessed where most of those are recessed or
  // empty (a reveal, a pane's frame). With origins the same rule moved the heads of windows
  // 4 cm apart onto one edge position (seminar 203 lost one), so it waits for that.
  if (w.no_origin && opt.reveal < opt.recess) {
    auto at = [&](int x, int y) { return static_cast<std::size_t>(y) * w.W + x; };
    auto shallow = [&](int x, int y) { return eff[at(x, y)] == kOcc && w.depth[at(x, y)] < -opt.reveal; };
    Integral like;  // recessed, empty or shallow, before any cell turns
    like.build(w.W, w.H, [&](int x, int y) { return eff[at(x, y)] == kEmpty || shallow(x, y) ? 1.0 : 0.0; });
    for (int y = 0; y < w.H; ++y)
      for (int x = 0; x < w.W; ++x)
        if (shallow(x, y) && like.sum(x - 1, y - 1, x + 2, y + 2) - 1 >= 5) eff[at(x, y)] = kEmpty;  // - 1: the cell itself
  }
  w.lab.swap(eff);
  // The edge image: Canny plus Sobel x/y magnitude of an 8-bit image of the depth, where cells
  // without points sit far below the surface (empty) or halfway (occluded). Occupied cells
  // without a point (sampling gaps between scan lines at grazing angles, filled by the
  // labelling) take their neighbours' depth: left at "no depth" they drew stripes of edges.
  auto gap_depth = [&](int x, int y) {
    double sum = 0;
    int n = 0;
    for (int dy = -2; dy <= 2; ++dy)
      for (int dx = -2; dx <= 2; ++dx) {
        const int xx = x + dx, yy = y + dy;
        if (xx < 0 || yy < 0 || xx >= w.W || yy >= w.H || lab_at(w, xx, yy) != kOcc) continue;
        const float d = depth_at(w, xx, yy);
        if (!std::isnan(d)) sum += d, ++n;
      }
    return n ? sum / n : 0.0;
  };
  cv::Mat img(w.H, w.W, CV_8U);
  for (int y = 0; y < w.H; ++y)
    for (int x = 0; x < w.W; ++x) {
      const std::uint8_t l = lab_at(w, x, y);
      const float d = depth_at(w, x, y);
      std::uint8_t v = 0;
      if (l == kOcc) v = static_cast<std::uint8_t>(std::clamp(160.0 + (std::isnan(d) ? gap_depth(x, y) : d) * 1200.0, 40.0, 255.0));
      else if (l == kOccl) v = 100;
      img.at<std::uint8_t>(w.H - 1 - y, x) = v;
    }
  w.gray = img;
  cv::Mat canny, gx, gy, mag;
  cv::Canny(img, canny, 40, 120);
  cv::Sobel(img, gx, CV_32F, 1, 0, 3);
  cv::Sobel(img, gy, CV_32F, 0, 1, 3);
  cv::magnitude(gx, gy, mag);
  cv::Mat sob = mag > 200;  // a step of about 50 grey levels (4 cm of depth, or a hole)
  cv::bitwise_or(canny, sob, w.edges);
  // Lines are searched per orientation: in one edge image the probabilistic Hough transform
  // spends the pixels of a window's top edge on a slanted line we then discard (seen on a
  // window with a pipe: its top line came and went with a 0.1 mm change of the wall plane).
  // Diagonal gradients (the jags of a one-pixel Canny line) count for both.
  cv::Mat ax = cv::abs(gx), ay = cv::abs(gy);
  cv::bitwise_and(w.edges, 2 * ax >= ay, w.edges_v);
  cv::bitwise_and(w.edges, 2 * ay >= ax, w.edges_h);

  auto E = [&](int x, int y) { return x >= 0 && y >= 0 && x < w.W && y < w.H && w.edges.at<std::uint8_t>(w.H - 1 - y, x) > 0; };
  w.occ.build(w.W, w.H, [&](int x, int y) { return lab_at(w, x, y) == kOcc ? 1.0 : 0.0; });
  w.occl.build(w.W, w.H, [&](int x, int y) { return lab_at(w, x, y) == kOccl ? 1.0 : 0.0; });
  w.emp.build(w.W, w.H, [&](int x, int y) { return lab_at(w, x, y) == kEmpty ? 1.0 : 0.0; });
  w.open_like.build(w.W, w.H, [&](int x, int y) {
    const std::uint8_t l = lab_at(w, x, y);
    const float d = depth_at(w, x, y);
    return (l == kEmpty || (l == kOcc && d < -0.025f)) ? 1.0 : 0.0;
  });
  // Wall: measured on the plane; recessed cells (a closed door leaf, a mullion) are opening-
  // like, protruding ones (a fan, a pipe) hide what is behind like occlusion does.
  w.wall.build(w.W, w.H, [&](int x, int y) {
    const float d = depth_at(w, x, y);
    return lab_at(w, x, y) == kOcc && std::fabs(d) <= 0.025f ? 1.0 : 0.0;
  });
  auto mwall = [&](int x, int y) {
    const std::size_t i = static_cast<std::size_t>(y) * w.W + x;
    return measured[i] && lab_at(w, x, y) == kOcc && std::fabs(w.depth[i]) <= 0.025f;
  };
  w.mwall.build(w.W, w.H, [&](int x, int y) { return mwall(x, y) ? 1.0 : 0.0; });
  w.mwz.build(w.W, w.H, [&](int x, int y) { return mwall(x, y) ? double(depth_at(w, x, y)) : 0.0; });
  auto occd = [&](int x, int y) { return lab_at(w, x, y) == kOcc && !std::isnan(depth_at(w, x, y)); };
  const double c = w.cell;
  w.n.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? 1.0 : 0.0; });
  w.sx.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? x * c : 0.0; });
  w.sy.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? y * c : 0.0; });
  w.sz.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? depth_at(w, x, y) : 0.0; });
  w.sxx.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? x * c * x * c : 0.0; });
  w.syy.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? y * c * y * c : 0.0; });
  w.sxy.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? x * c * y * c : 0.0; });
  w.sxz.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? x * c * depth_at(w, x, y) : 0.0; });
  w.syz.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? y * c * depth_at(w, x, y) : 0.0; });
  w.szz.build(w.W, w.H, [&](int x, int y) { return occd(x, y) ? double(depth_at(w, x, y)) * depth_at(w, x, y) : 0.0; });
  // Edge support of sides: an edge pixel within one cell of the side counts.
  w.ecol.build(w.W, w.H, [&](int x, int y) { return E(x - 1, y) || E(x, y) || E(x + 1, y) ? 1.0 : 0.0; });
  w.erow.build(w.W, w.H, [&](int x, int y) { return E(x, y - 1) || E(x, y) || E(x, y + 1) ? 1.0 : 0.0; });
  return w;
}

// RMS of the least-squares plane z = a x + b y + d over the measured cells of a rectangle,
// from the summed moments (O(1) per candidate).
double plane_rms(const WallImages& w, int x0, int y0, int x1, int y1) {
  const double n = w.n.sum(x0, y0, x1, y1);
  if (n < 6) return 0;
  const double Sx = w.sx.sum(x0, y0, x1, y1), Sy = w.sy.sum(x0, y0, x1, y1), Sz = w.sz.sum(x0, y0, x1, y1);
  cv::Matx33d A(w.sxx.sum(x0, y0, x1, y1), w.sxy.sum(x0, y0, x1, y1), Sx, w.sxy.sum(x0, y0, x1, y1), w.syy.sum(x0, y0, x1, y1), Sy, Sx, Sy, n);
  cv::Vec3d b(w.sxz.sum(x0, y0, x1, y1), w.syz.sum(x0, y0, x1, y1), Sz);
  cv::Vec3d p;
  if (!cv::solve(A, b, p, cv::DECOMP_CHOLESKY)) return 0;
  // Residual sum of squares = Szz - p·b for the normal-equation solution.
  const double rss = w.szz.sum(x0, y0, x1, y1) - p.dot(b);
  return std::sqrt(std::max(0.0, rss) / n);
}

struct Position {
  double at = 0, length = 0;
};

// Line positions (cells) along one axis, merged within 2 cells, strongest first, capped.
std::vector<int> positions(std::vector<Position> ps, int limit, int border) {
  std::sort(ps.begin(), ps.end(), [](auto& a, auto& b) { return a.at < b.at; });
  std::vector<Position> merged;
  for (auto& p : ps) {
    if (!merged.empty() && p.at - merged.back().at / std::max(merged.back().length, 1e-9) <= 2.0) {
      merged.back().at += p.at * p.length, merged.back().length += p.length;
    } else {
      merged.push_back({p.at * p.length, p.length});
    }
  }
  for (auto& m : merged) m.at /= std::max(m.length, 1e-9);
  std::sort(merged.begin(), merged.end(), [](auto& a, auto& b) { return a.length > b.length; });
  if (static_cast<int>(merged.size()) > limit) merged.resize(static_cast<std::size_t>(limit));
  std::vector<int> out = {0, border};  // the wall's own borders bound openings too (a door's bottom)
  for (auto& m : merged) out.push_back(static_cast<int>(std::lround(m.at)));
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

double side_v(const WallImages& w, int x, int y0, int y1) {  // vertical side at column boundary x
  if (x <= 0 || x >= w.W) return 1.0;
  const int c = std::clamp(x, 0, w.W - 1);
  return w.ecol.sum(c, y0, c + 1, y1) / std::max(1, y1 - y0);
}
double side_h(const WallImages& w, int y, int x0, int x1) {
  if (y <= 0 || y >= w.H) return 1.0;
  const int r = std::clamp(y, 0, w.H - 1);
  return w.erow.sum(x0, r, x1, r + 1) / std::max(1, x1 - x0);
}

void features(const WallImages& w, Candidate& c, double sl, double sr, double sb, double st) {
  const double cell = w.cell;
  const int x0 = c.x0, x1 = c.x1, y0 = c.y0, y1 = c.y1;
  const double area_cells = static_cast<double>(x1 - x0) * (y1 - y0);
  const double wd = (x1 - x0) * cell, ht = (y1 - y0) * cell;
  const double occ = w.occ.sum(x0, y0, x1, y1) / area_cells, occl = w.occl.sum(x0, y0, x1, y1) / area_cells,
               emp = w.emp.sum(x0, y0, x1, y1) / area_cells;
  // Depth contrast: mean depth inside against a band of 3 cells around (measured cells only).
  const double nin = w.n.sum(x0, y0, x1, y1), zin = w.sz.sum(x0, y0, x1, y1);
  const double nall = w.n.sum(x0 - 3, y0 - 3, x1 + 3, y1 + 3) - nin, zall = w.sz.sum(x0 - 3, y0 - 3, x1 + 3, y1 + 3) - zin;
  const double contrast = (nin > 10 && nall > 10) ? std::fabs(zin / nin - zall / nall) : 0.0;
  // Position along the wall, seen as in the rooms the SVM learnt on: a door 8 m into a
  // corridor's 20 m wall is one 3 m from the corner, and its share of the wall's length is
  // taken on at most 8 m of wall (else every door of a long wall is out of distribution).
  const double span = std::min<double>(w.W, std::round(8.0 / cell));
  c.f = {static_cast<float>(wd * ht),
         static_cast<float>(wd / ht),
         static_cast<float>(std::min(1.0, (x1 - x0) / span)),
         static_cast<float>(static_cast<double>(y1 - y0) / w.H),
         static_cast<float>((w.H - y1) * cell),
         static_cast<float>(y0 * cell),
         static_cast<float>(std::min(3.0, x0 * cell)),
         static_cast<float>(std::min(3.0, (w.W - x1) * cell)),
         static_cast<float>(plane_rms(w, x0, y0, x1, y1)),
         static_cast<float>(occ),
         static_cast<float>(occl),
         static_cast<float>(emp),
         0.0f,  // interior rectangles (after all candidates exist)
         (sl >= 0.5 && sr >= 0.5 && st >= 0.5 && sb < 0.3 && y0 > 0) || (y0 == 0 && st >= 0.5) ? 1.0f : 0.0f,  // inverted U (own)
         static_cast<float>((sl + sr + sb + st) / 4),
         static_cast<float>(contrast)};
  // Selection score in m²: opening-like cells gained minus wall and unknown cells taken in,
  // so the whole of a window with a mullion beats either half, and a frame too large loses.
  const double like = w.open_like.sum(x0, y0, x1, y1), wall = w.wall.sum(x0, y0, x1, y1);
  const double unknown = area_cells - like - wall;  // occluded or protruding
  c.score = (like - 2.0 * wall - 0.2 * unknown) * cell * cell + 0.05 * c.f[14];
}

struct Model {
  cv::Ptr<cv::ml::SVM> svm;
  std::vector<double> mean, sd;
};

Model load_model(const std::string& path) {
  Model m;
  cv::FileStorage fs;
  if (path.empty()) fs.open(builtin_opening_model(), cv::FileStorage::READ | cv::FileStorage::MEMORY);
  else fs.open(path, cv::FileStorage::READ);
  if (!fs.isOpened()) throw InputError((path.empty() ? std::string("built-in opening model") : path) + ": cannot read the SVM model");
  if (static_cast<int>(fs["features"]) != kOpeningFeatures)
    throw InputError((path.empty() ? std::string("built-in opening model") : path) + ": expects " + std::to_string(static_cast<int>(fs["features"])) +
                     " features, this build computes " + std::to_string(kOpeningFeatures) + "; retrain with `roomtrace train`");
  fs["mean"] >> m.mean;
  fs["sd"] >> m.sd;
  m.svm = cv::ml::SVM::create();
  m.svm->read(fs["svm"]);
  if (!m.svm->isTrained()) throw InputError("opening model: the SVM is not trained");
  return m;
}

cv::Mat scaled(const std::vector<std::array<float, kOpeningFeatures>>& x, const std::vector<double>& mean, const std::vector<double>& sd) {
  cv::Mat m(static_cast<int>(x.size()), kOpeningFeatures, CV_32F);
  for (int i = 0; i < m.rows; ++i)
    for (int k = 0; k < kOpeningFeatures; ++k) m.at<float>(i, k) = static_cast<float>((x[i][k] - mean[k]) / sd[k]);
  return m;
}

double iou(const Candidate& a, const Candidate& b) {
  const int ix = std::max(0, std::min(a.x1, b.x1) - std::max(a.x0, b.x0)), iy = std::max(0, std::min(a.y1, b.y1) - std::max(a.y0, b.y0));
  const double inter = static_cast<double>(ix) * iy;
  const double ua = static_cast<double>(a.x1 - a.x0) * (a.y1 - a.y0) + static_cast<double>(b.x1 - b.x0) * (b.y1 - b.y0) - inter;
  return inter / std::max(ua, 1.0);
}
bool inside(const Candidate& a, const Candidate& b) {  // a within b
  return a.x0 >= b.x0 && a.x1 <= b.x1 && a.y0 >= b.y0 && a.y1 <= b.y1;
}
// Two rectangles for one opening: they overlap by more than a tenth, or one holds the other.
bool overlaps(const Candidate& a, const Candidate& b) { return iou(a, b) > 0.1 || inside(a, b) || inside(b, a); }

// Moves each side by up to 3 cells to where "opening-like" cells start (the edge pixel may
// lie on either side of the true boundary).
void refine(const WallImages& w, Candidate& c) {
  auto col = [&](int x) { return x < 0 || x >= w.W ? 0.0 : w.open_like.sum(x, c.y0, x + 1, c.y1) / std::max(1, c.y1 - c.y0); };
  auto row = [&](int y) { return y < 0 || y >= w.H ? 0.0 : w.open_like.sum(c.x0, y, c.x1, y + 1) / std::max(1, c.x1 - c.x0); };
  auto best = [](int at, auto&& in, auto&& out) {
    int b = at;
    double bv = -1e9;
    for (int k = at - 3; k <= at + 3; ++k) {
      const double v = in(k) - out(k);
      if (v > bv + 1e-9) bv = v, b = k;
    }
    return b;
  };
  c.x0 = best(c.x0, [&](int k) { return col(k); }, [&](int k) { return col(k - 1); });
  c.x1 = best(c.x1, [&](int k) { return col(k - 1); }, [&](int k) { return col(k); });
  if (c.y0 > 0) c.y0 = best(c.y0, [&](int k) { return row(k); }, [&](int k) { return row(k - 1); });
  c.y1 = best(c.y1, [&](int k) { return row(k - 1); }, [&](int k) { return row(k); });
  c.x0 = std::clamp(c.x0, 0, w.W - 1), c.x1 = std::clamp(c.x1, c.x0 + 1, w.W);
  c.y0 = std::clamp(c.y0, 0, w.H - 1), c.y1 = std::clamp(c.y1, c.y0 + 1, w.H);
}

void debug_images(const std::string& dir, const std::string& id, const WallImages& w, const std::vector<cv::Vec4i>& lines,
                  const std::vector<Candidate>& cands, const std::vector<Candidate>& finals) {
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  Image<std::uint8_t> e(w.W, w.H);
  std::copy(w.edges.datastart, w.edges.dataend, e.data.begin());
  write_png((fs::path(dir) / (id + "_edges.png")).string(), e);
  std::copy(w.gray.datastart, w.gray.dataend, e.data.begin());
  write_png((fs::path(dir) / (id + "_gray.png")).string(), e);
  cv::Mat rgb(w.H, w.W, CV_8UC3, cv::Scalar(0, 0, 0));
  for (auto& l : lines) cv::line(rgb, {l[0], l[1]}, {l[2], l[3]}, cv::Scalar(255, 255, 0), 1);
  std::vector<std::uint8_t> buf(rgb.datastart, rgb.dataend);
  write_png_rgb((fs::path(dir) / (id + "_lines.png")).string(), w.W, w.H, buf);
  cv::Mat cr(w.H, w.W, CV_8UC3, cv::Scalar(0, 0, 0));
  for (auto& c : cands)
    if (c.accepted) cv::rectangle(cr, {c.x0, w.H - c.y1}, {c.x1 - 1, w.H - 1 - c.y0}, cv::Scalar(90, 90, 90), 1);
  for (auto& c : finals) cv::rectangle(cr, {c.x0, w.H - c.y1}, {c.x1 - 1, w.H - 1 - c.y0}, cv::Scalar(0, 255, 0), 1);
  std::vector<std::uint8_t> b2(cr.datastart, cr.dataend);
  write_png_rgb((fs::path(dir) / (id + "_candidates.png")).string(), w.W, w.H, b2);
  // Every candidate as text: cells [x0, x1) x [y0, y1) from the bottom, SVM decision,
  // selection score and features; the finals after them.
  std::FILE* f = std::fopen((fs::path(dir) / (id + "_candidates.txt")).string().c_str(), "w");
  if (!f) return;
  auto put = [&](const char* tag, const Candidate& c) {
    std::fprintf(f, "%s %d %d %d %d dec %.3f score %.4f", tag, c.x0, c.x1, c.y0, c.y1, c.decision, c.score);
    for (float v : c.f) std::fprintf(f, " %.3g", v);
    std::fprintf(f, "\n");
  };
  for (auto& l : lines) std::fprintf(f, "line %d %d %d %d\n", l[0], w.H - l[1], l[2], w.H - l[3]);  // bottom-up rows
  for (auto& c : cands) put(c.accepted ? "acc" : "rej", c);
  for (auto& c : finals) put("final", c);
  std::fclose(f);
}

// Wall across a rectangle: a run of at least `run` columns (or rows), each on the plane over
// 60 % of the rectangle's height (width) and crossed by no opening (fewer than 10 % of its
// cells opening-like), and flush with the wall around the rectangle (mean depth of its
// measured wall cells within 1 cm of theirs; sampling gaps take their neighbours' depth and
// would mix a fan's with a pipe's). Two doors and the pier between them are two openings,
// not one; a mullion or a pipe (narrower, or off the plane) is no pier, and neither is a fan
// mounted in a window 2 cm behind the plane, nor one with the window open above or below it.
bool wall_strip(const WallImages& w, int x0, int x1, int y0, int y1, int run) {
  const double h = y1 - y0, wd = x1 - x0;
  const double band_n = w.mwall.sum(x0 - 3, y0 - 3, x1 + 3, y1 + 3) - w.mwall.sum(x0, y0, x1, y1);
  const double band_z = band_n >= 10 ? (w.mwz.sum(x0 - 3, y0 - 3, x1 + 3, y1 + 3) - w.mwz.sum(x0, y0, x1, y1)) / band_n : 0.0;
  auto flush = [&](int a0, int b0, int a1, int b1) {
    const double n = w.mwall.sum(a0, b0, a1, b1);
    return n == 0 || std::fabs(w.mwz.sum(a0, b0, a1, b1) / n - band_z) <= 0.01;
  };
  int k = 0;
  for (int x = x0 + 1; x < x1 - 1; ++x) {
    const bool pier = w.wall.sum(x, y0, x + 1, y1) >= 0.6 * h && w.open_like.sum(x, y0, x + 1, y1) < std::max(2.0, 0.1 * h);
    if ((k = pier ? k + 1 : 0) >= run && flush(x + 1 - run, y0, x + 1, y1)) return true;
  }
  k = 0;
  for (int y = y0 + 1; y < y1 - 1; ++y) {
    const bool band = w.wall.sum(x0, y, x1, y + 1) >= 0.6 * wd && w.open_like.sum(x0, y, x1, y + 1) < std::max(2.0, 0.1 * wd);
    if ((k = band ? k + 1 : 0) >= run && flush(x0, y + 1 - run, x1, y + 1)) return true;
  }
  return false;
}

std::vector<Candidate> candidates_of(const WallImages& w, const OpeningOptions& opt, WallOpenings* st, std::vector<cv::Vec4i>* keep_lines) {
  std::vector<cv::Vec4i> vert, horiz;
  const double c = w.cell;
  const int votes = std::max(8, static_cast<int>(opt.min_line / c / 2));
  cv::HoughLinesP(w.edges_v, vert, 1, CV_PI / 180, votes, opt.min_line / c, opt.line_gap / c);
  cv::HoughLinesP(w.edges_h, horiz, 1, CV_PI / 180, votes, opt.min_line / c, opt.line_gap / c);
  std::vector<Position> pu, pv;
  // A line is kept when it is within line_angle_deg of the axis, or when at least 15 cells
  // long it drifts by at most 2 cells end to end: an edge is a band 2-3 pixels wide (Canny
  // plus Sobel), and the probabilistic transform often spends a side's pixels on a segment
  // slanted across that band (a window's side between a pipe and the wall: 18 rows, 2 cells
  // of drift, 6.3°). Shorter ones stay out: sparse clouds' jagged edges are full of them.
  const double tol = std::tan(opt.line_angle_deg * M_PI / 180);
  auto axis = [&](double along, double across) { return across <= tol * along || (along >= 15 && across <= 2); };
  std::vector<cv::Vec4i> kept;
  for (auto& l : vert) {
    const double dx = l[2] - l[0], dy = l[3] - l[1];
    if (axis(std::fabs(dy), std::fabs(dx))) pu.push_back({(l[0] + l[2]) / 2.0, std::fabs(dy)}), kept.push_back(l);
  }
  for (auto& l : horiz) {
    const double dx = l[2] - l[0], dy = l[3] - l[1];
    if (axis(std::fabs(dx), std::fabs(dy))) pv.push_back({w.H - (l[1] + l[3]) / 2.0, std::fabs(dx)}), kept.push_back(l);  // bottom-up
  }
  // No origin known (a cloud resampled to 5-7 cm): an opening's side is a jagged edge band
  // 3-5 cells wide, which the probabilistic transform spends on slanted segments it then
  // drops (a merged basement's window behind its pipe had its top and sill but neither
  // side). There a side is also a run of edge pixels along a 3-cell band (gaps up to line_gap
  // bridged, at least min_line long) that parts an opening from wall: beside the run, one
  // side opening-like and the other plane wall (2-4 cells out, past the band) over half its length. Clutter's
  // edges (furniture before an RGB-D wall, a cabinet's panels) have no wall on either side.
  if (w.no_origin) {
    const int need = static_cast<int>(std::ceil(opt.min_line / c)), gap = std::max(1, static_cast<int>(std::lround(opt.line_gap / c)));
    auto parts = [&](bool vertical, int k, int t0, int t1) {  // boundary between k-1 and k; [t0, t1] along it (bottom-up rows)
      auto frac = [&](const Integral& I, int a0, int a1) {
        if (a0 < 0 || (vertical ? a1 > w.W : a1 > w.H)) return 0.0;
        const double n = static_cast<double>(a1 - a0) * (t1 - t0 + 1);
        return (vertical ? I.sum(a0, t0, a1, t1 + 1) : I.sum(t0, a0, t1 + 1, a1)) / n;
      };
      // 2-4 cells out: the jagged band itself is neither
      const double open_lo = frac(w.open_like, k - 5, k - 2), open_hi = frac(w.open_like, k + 2, k + 5);
      const double wall_lo = frac(w.wall, k - 5, k - 2), wall_hi = frac(w.wall, k + 2, k + 5);
      return (open_lo >= 0.5 && wall_hi >= 0.5) || (open_hi >= 0.5 && wall_lo >= 0.5);
    };
    auto runs = [&](const cv::Mat& e, bool vertical, std::vector<Position>& out) {
      const int n = vertical ? w.W : w.H, len = vertical ? w.H : w.W;
      for (int k = 1; k + 1 < n; ++k) {
        int start = -1, last = -1000;
        auto close = [&] {
          if (start < 0 || last - start + 1 < need) return;
          // image rows top-down -> bottom-up rows; horizontal lines: k is an image row
          const int kk = vertical ? k : w.H - k, t0 = vertical ? w.H - 1 - last : start, t1 = vertical ? w.H - 1 - start : last;
          if (parts(vertical, kk, t0, t1)) out.push_back({static_cast<double>(kk), static_cast<double>(last - start + 1)});
        };
        for (int t = 0; t < len; ++t) {
          bool on = false;
          for (int d = -1; d <= 1; ++d) on |= vertical ? e.at<std::uint8_t>(t, k + d) > 0 : e.at<std::uint8_t>(k + d, t) > 0;
          if (!on) continue;
          if (t - last > gap + 1) close(), start = t;
          last = t;
        }
        close();
      }
    };
    runs(w.edges_v, true, pu);
    runs(w.edges_h, false, pv);
  }
  const std::vector<int> xs = positions(pu, opt.max_positions, w.W), ys = positions(pv, opt.max_positions, w.H);
  if (st) st->lines = static_cast<int>(kept.size()), st->positions_u = static_cast<int>(xs.size()), st->positions_v = static_cast<int>(ys.size());
  if (keep_lines) *keep_lines = kept;
  std::vector<Candidate> out;
  const int wmin = static_cast<int>(std::ceil(opt.min_width / c)), wmax = static_cast<int>(opt.max_width / c);
  const int hmin = static_cast<int>(std::ceil(opt.min_height / c)), hmax = static_cast<int>(opt.max_height / c);
  const int strip = std::max(2, static_cast<int>(std::lround(opt.pier / c)));
  for (std::size_t a = 0; a < xs.size(); ++a)
    for (std::size_t b = a + 1; b < xs.size(); ++b) {
      const int x0 = xs[a], x1 = xs[b];
      if (x1 - x0 < wmin) continue;
      if (x1 - x0 > wmax) break;
      for (std::size_t p = 0; p < ys.size(); ++p)
        for (std::size_t q = p + 1; q < ys.size(); ++q) {
          const int y0 = ys[p], y1 = ys[q];
          if (y1 - y0 < hmin) continue;
          if (y1 - y0 > hmax) break;
          if ((x1 - x0) * c * (y1 - y0) * c < opt.min_area) continue;
          if (x0 == 0 && x1 == w.W) continue;  // a whole-wall band is no opening
          const double sl = side_v(w, x0, y0, y1), sr = side_v(w, x1, y0, y1), sb = side_h(w, y0, x0, x1), stp = side_h(w, y1, x0, x1);
          if (sl < opt.min_side_support || sr < opt.min_side_support || stp < opt.min_side_support) continue;
          if (sb < opt.min_side_support && y0 > 0) continue;
          if (wall_strip(w, x0, x1, y0, y1, strip)) continue;
          Candidate cd;
          cd.x0 = x0, cd.x1 = x1, cd.y0 = y0, cd.y1 = y1;
          features(w, cd, sl, sr, sb, stp);
          out.push_back(cd);
        }
    }
  if (static_cast<int>(out.size()) > opt.max_candidates) {
    std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.f[14] > b.f[14]; });
    out.resize(static_cast<std::size_t>(opt.max_candidates));
  }
  // Interior rectangles and inverted-U shapes inside each candidate.
  std::vector<std::size_t> order(out.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return out[a].x0 < out[b].x0; });
  for (std::size_t ii = 0; ii < order.size(); ++ii) {
    Candidate& o = out[order[ii]];
    int interior = 0, us = static_cast<int>(o.f[13]);
    for (std::size_t jj = ii + 1; jj < order.size() && out[order[jj]].x0 < o.x1; ++jj) {
      const Candidate& i = out[order[jj]];
      if (i.x0 > o.x0 && i.x1 < o.x1 && i.y0 >= o.y0 && i.y1 < o.y1) ++interior, us += static_cast<int>(i.f[13]);
    }
    o.f[12] = static_cast<float>(interior), o.f[13] = static_cast<float>(us);
  }
  return out;
}

// Points near one wall in its grid frame: u along, v up (m from the grid origin), e into the room.
struct WallPoint {
  float u, v, e;
};
// What wall_points gathers for one wall: the points in front of it up to `reach`; when
// `keep` is given, only those whose u lies in one of its intervals.
struct WallQuery {
  const SurfaceLabels* s;
  double reach;
  std::vector<std::pair<double, double>> keep;
  bool all = true;  // keep ignored
};

// Every query's points in one pass; points are tested only against the queries whose box
// (in plan, 1 m cells) they fall in.
std::vector<std::vector<WallPoint>> wall_points(const PointSource& src, const std::vector<WallQuery>& qs) {
  std::vector<std::vector<WallPoint>> out(qs.size());
  if (qs.empty()) return out;
  const Vec3d& off = src.offset();
  struct Box {
    double x0, y0, x1, y1;
    std::size_t q;
  };
  std::vector<Box> boxes;
  for (std::size_t k = 0; k < qs.size(); ++k) {
    const auto& g = qs[k].s->grid;
    const auto& n = qs[k].s->normal;
    std::vector<std::pair<double, double>> us = qs[k].all ? std::vector<std::pair<double, double>>{{-0.2, g.width * g.cell + 0.2}} : qs[k].keep;
    for (auto [u0, u1] : us) {
      Box b{1e300, 1e300, -1e300, -1e300, k};
      for (int c = 0; c < 8; ++c) {
        const double u = c & 1 ? u1 : u0, v = c & 2 ? g.height * g.cell : 0.0, e = c & 4 ? qs[k].reach : 0.0;
        const double x = g.origin[0] + u * g.u[0] + v * g.v[0] + e * n[0], y = g.origin[1] + u * g.u[1] + v * g.v[1] + e * n[1];
        b.x0 = std::min(b.x0, x), b.y0 = std::min(b.y0, y), b.x1 = std::max(b.x1, x), b.y1 = std::max(b.y1, y);
      }
      boxes.push_back(b);
    }
  }
  double X0 = 1e300, Y0 = 1e300, X1 = -1e300, Y1 = -1e300;
  for (auto& b : boxes) X0 = std::min(X0, b.x0), Y0 = std::min(Y0, b.y0), X1 = std::max(X1, b.x1), Y1 = std::max(Y1, b.y1);
  const int gw = static_cast<int>(std::ceil(X1 - X0)) + 3, gh = static_cast<int>(std::ceil(Y1 - Y0)) + 3;
  std::vector<std::vector<std::uint32_t>> cells(static_cast<std::size_t>(gw) * gh);
  for (auto& b : boxes)
    for (int j = static_cast<int>(std::floor(b.y0 - Y0)) + 1; j <= static_cast<int>(std::floor(b.y1 - Y0)) + 1; ++j)
      for (int i = static_cast<int>(std::floor(b.x0 - X0)) + 1; i <= static_cast<int>(std::floor(b.x1 - X0)) + 1; ++i) {
        auto& c = cells[static_cast<std::size_t>(j) * gw + i];
        if (std::find(c.begin(), c.end(), b.q) == c.end()) c.push_back(static_cast<std::uint32_t>(b.q));
      }
  struct Local {
    double o[3], U, V;
  };
  std::vector<Local> loc;
  for (auto& q : qs) {
    const auto& g = q.s->grid;
    loc.push_back({{g.origin[0] - off[0], g.origin[1] - off[1], g.origin[2] - off[2]}, g.width * g.cell, g.height * g.cell});
  }
  src.for_each([&](const PointChunk& c) {
    for (std::size_t j = 0; j < c.n; ++j) {
      const float* p = c.xyz + 3 * j;
      const int ci = static_cast<int>(std::floor(off[0] + p[0] - X0)) + 1, cj = static_cast<int>(std::floor(off[1] + p[1] - Y0)) + 1;
      if (ci < 0 || cj < 0 || ci >= gw || cj >= gh) continue;
      for (auto k : cells[static_cast<std::size_t>(cj) * gw + ci]) {
        const WallQuery& w = qs[k];
        const SurfaceLabels& s = *w.s;
        const auto& g = s.grid;
        const double* o = loc[k].o;
        const double q[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]};
        const double e = q[0] * s.normal[0] + q[1] * s.normal[1] + q[2] * s.normal[2];
        if (e < 0.02 || e > w.reach) continue;
        const double u = q[0] * g.u[0] + q[1] * g.u[1] + q[2] * g.u[2], v = q[0] * g.v[0] + q[1] * g.v[1] + q[2] * g.v[2];
        if (u < -0.2 || u > loc[k].U + 0.2 || v < 0 || v > loc[k].V) continue;
        if (!w.all && std::none_of(w.keep.begin(), w.keep.end(), [&](const auto& r) { return u >= r.first && u <= r.second; })) continue;
        out[k].push_back({static_cast<float>(u), static_cast<float>(v), static_cast<float>(e)});
      }
    }
  });
  return out;
}

// An open leaf at the side u = at of a floor-reaching gap [u0, u1] x [0, h] (m): a thin
// vertical face standing into the room, as long as the gap is wide: points within 6 cm of
// the side cover `coverage` of its (depth x height) bins up to 0.9 of the width, and the bins
// from 1.4 to 2 widths out stay mostly empty (a wall corner or a cabinet side runs on).
bool leaf_at(const std::vector<WallPoint>& pts, double at, double width, double h, double coverage) {
  const double be = 0.06, bv = 0.1;
  const int ne = std::max(1, static_cast<int>(std::floor(0.9 * width / be))), nv = std::max(1, static_cast<int>(std::floor((h - 0.4) / bv)));
  const int nf = std::max(1, static_cast<int>(std::floor(0.6 * width / be)));
  std::vector<std::uint8_t> near(static_cast<std::size_t>(ne) * nv, 0), far(static_cast<std::size_t>(nf) * nv, 0);
  for (const auto& p : pts) {
    if (std::fabs(p.u - at) > 0.06 || p.v < 0.2 || p.v >= 0.2 + nv * bv) continue;
    const int j = static_cast<int>((p.v - 0.2) / bv);
    const double e = p.e - 0.05;
    if (e >= 0 && e < ne * be) near[static_cast<std::size_t>(j) * ne + static_cast<int>(e / be)] = 1;
    const double ef = p.e - 1.4 * width;
    if (ef >= 0 && ef < nf * be) far[static_cast<std::size_t>(j) * nf + static_cast<int>(ef / be)] = 1;
  }
  const double cn = std::accumulate(near.begin(), near.end(), 0.0) / near.size(), cf = std::accumulate(far.begin(), far.end(), 0.0) / far.size();
  return cn >= coverage && cf < 0.5 * coverage;
}

// An open leaf measured from its points alone: `pts` are the points within 5 cm of u = at
// (a hinge). A door leaf is a thin face standing into the
// room from the floor to the door's head, as long as the door is wide, with nothing beyond
// its free end; its length and top give the door's width and height where the gap itself
// tells nothing (hidden behind a column from wherever the scan was taken). Returns false
// when the face is no leaf (too short, too low, or running on: a wall corner, a cabinet side).
struct LeafFace {
  double length = 0, top = 0;
  int points = 0;
};
bool measure_leaf(const std::vector<WallPoint>& pts, double coverage, double min_len, double max_len, double min_top, double wall_top,
                  LeafFace& out) {
  // Bins of 6 cm out from the wall and 10 cm up, between floor and ceiling (their points and
  // a pipe under the ceiling are no leaf); the leaf's length is read where every door leaf
  // stands (0.3 m to min_top), its top from there up.
  const double be = 0.06, bv = 0.1, e0 = 0.05, v0 = 0.1, reach = max_len + 0.8;
  const int ne = static_cast<int>(std::ceil((reach - e0) / be)), nv = static_cast<int>(std::floor((wall_top - 0.1 - v0) / bv));
  if (nv < 4) return false;
  std::vector<std::uint8_t> hit(static_cast<std::size_t>(ne) * nv, 0);
  for (const auto& p : pts) {
    if (p.e < e0 || p.v < v0) continue;
    const int i = static_cast<int>((p.e - e0) / be), j = static_cast<int>((p.v - v0) / bv);
    if (i < ne && j < nv) hit[static_cast<std::size_t>(i) * nv + j] = 1;
  }
  const int j0 = static_cast<int>(std::ceil((0.3 - v0) / bv)), j1 = std::min(nv, static_cast<int>((min_top - v0) / bv));
  if (j1 <= j0) return false;
  auto frac = [&](int i) {
    double n = 0;
    for (int j = j0; j < j1; ++j) n += hit[static_cast<std::size_t>(i) * nv + j];
    return n / (j1 - j0);
  };
  // The covered run from the wall out (one thin bin bridged: 6 cm samples on 6 cm bins).
  int run = 0;
  for (int i = 0; i < ne; ++i) {
    if (frac(i) >= coverage) run = i + 1;
    else if (i > run) break;
  }
  if (run == 0) return false;
  // Its top: the rows above min_top still covered over the run, one thin row bridged.
  int jt = j1;
  for (int j = j1; j < nv; ++j) {
    double n = 0;
    for (int i = 0; i < run; ++i) n += hit[static_cast<std::size_t>(i) * nv + j];
    if (n >= coverage * run) jt = j + 1;
    else if (j > jt) break;
  }
  double len = 0, top = 0;
  int n = 0;
  for (const auto& p : pts)
    if (p.e >= e0 && p.e < e0 + run * be && p.v >= v0 && p.v < v0 + jt * bv) {
      len = std::max(len, static_cast<double>(p.e)), top = std::max(top, static_cast<double>(p.v));
      if (p.v >= 0.3 && p.v < min_top) ++n;
    }
  if (len < min_len || len > max_len || top < min_top) return false;
  // Nothing beyond the free end (a corner's wall or a cabinet's side runs on).
  const int f0 = static_cast<int>(std::ceil((len + 0.12 - e0) / be)), f1 = std::min(ne, static_cast<int>((len + 0.6 - e0) / be));
  double far = 0;
  for (int i = f0; i < f1; ++i) far += frac(i);
  if (f1 > f0 && far / (f1 - f0) >= 0.5 * coverage) return false;
  out = {len, top, n};
  return true;
}

}  // namespace

std::vector<Candidate> wall_candidates(const SurfaceLabels& s, const OpeningOptions& opt, WallOpenings* stats) {
  const WallImages w = prepare(s, opt);
  return candidates_of(w, opt, stats, nullptr);
}

std::vector<std::vector<ThroughTrim>> through_wall(const OpeningsResult& ops, const OcclusionResult& occ,
                                                   const std::vector<std::pair<std::string, std::string>>& opposite) {
  std::vector<std::vector<ThroughTrim>> out(ops.walls.size());
  std::map<std::string, const SurfaceLabels*> surface;
  for (auto& s : occ.surfaces) surface[s.id] = &s;
  for (std::size_t wi = 0; wi < ops.walls.size(); ++wi) {
    auto it = surface.find(ops.walls[wi].surface);
    if (it == surface.end()) continue;
    const SurfaceLabels& A = *it->second;
    for (std::size_t oi = 0; oi < ops.walls[wi].openings.size(); ++oi) {
      const Opening& o = ops.walls[wi].openings[oi];
      double lo = o.u0, hi = o.u1;
      for (auto& [a, b] : opposite) {
        auto bt = surface.find(b);
        if (a != A.id || bt == surface.end() || bt->second->labels.data.empty()) continue;
        const SurfaceLabels& B = *bt->second;
        // Per column of the opening (A's cells): is the other face wall there, or its hole?
        const double c = A.grid.cell, cb = B.grid.cell;
        const int x0 = static_cast<int>(std::lround(lo / c)), x1 = static_cast<int>(std::lround(hi / c));
        const int y0 = static_cast<int>(std::lround(o.v0 / c)), y1 = static_cast<int>(std::lround(o.v1 / c));
        if (x1 <= x0 || y1 <= y0) continue;
        std::vector<char> wall(static_cast<std::size_t>(x1 - x0), 0);
        bool hole = false;
        for (int x = x0; x < x1; ++x) {
          int inside = 0, occupied = 0;
          for (int y = y0; y < y1; ++y) {
            double d[3];
            for (int k = 0; k < 3; ++k) d[k] = A.grid.origin[k] + (x + 0.5) * c * A.grid.u[k] + (y + 0.5) * c * A.grid.v[k] - B.grid.origin[k];
            const int bx = static_cast<int>(std::floor((d[0] * B.grid.u[0] + d[1] * B.grid.u[1] + d[2] * B.grid.u[2]) / cb));
            const int by = static_cast<int>(std::floor((d[0] * B.grid.v[0] + d[1] * B.grid.v[1] + d[2] * B.grid.v[2]) / cb));
            if (bx < 0 || by < 0 || bx >= B.labels.width || by >= B.labels.height) continue;
            const std::uint8_t l = B.labels.at(bx, B.labels.height - 1 - by);
            if (l == static_cast<std::uint8_t>(CellLabel::none)) continue;
            hole |= l == kOpening;
            ++inside, occupied += l == static_cast<std::uint8_t>(CellLabel::occupied);
          }
          wall[static_cast<std::size_t>(x - x0)] = inside >= 0.3 * (y1 - y0) && occupied >= 0.6 * inside;
        }
        // Without its hole on the other face (a closed leaf flush with it) nothing is known.
        if (!hole) continue;
        int a0 = x0, a1 = x1;
        while (a0 < a1 && wall[static_cast<std::size_t>(a0 - x0)]) ++a0;
        while (a1 > a0 && wall[static_cast<std::size_t>(a1 - 1 - x0)]) --a1;
        lo = a0 * c, hi = a1 * c;
      }
      if (lo > o.u0 + 1e-9 || hi < o.u1 - 1e-9) out[wi].push_back({oi, lo, hi});
    }
  }
  return out;
}

OpeningsResult detect_openings(OcclusionResult& occ, const std::vector<double>& floor_z, const OpeningOptions& opt, const Context& ctx,
                               const PointSource* cloud, const std::vector<std::pair<std::string, std::string>>& opposite) {
  opt.check();
  const double t0 = now_seconds();
  OpeningsResult res;
  const Model model = load_model(opt.model);
  res.summary.model = opt.model.empty() ? "built-in" : opt.model;
  std::vector<std::size_t> walls;
  for (std::size_t k = 0; k < occ.surfaces.size(); ++k)
    if (occ.surfaces[k].kind == "wall") walls.push_back(k);
  res.walls.resize(walls.size());
  const double reach = std::min(opt.max_width * 2.2, 4.0);
  // Walls seen from no known origin need the points in front of them before detection
  // (shadows, leaves of rejected gaps): one pass for all of them.
  std::vector<std::vector<WallPoint>> front_points(walls.size());
  if (cloud) {
    std::vector<WallQuery> qs;
    std::vector<std::size_t> of;
    for (std::size_t wi = 0; wi < walls.size(); ++wi)
      if (!occ.surfaces[walls[wi]].blocked.data.empty()) qs.push_back({&occ.surfaces[walls[wi]], reach, {}, true}), of.push_back(wi);
    auto got = wall_points(*cloud, qs);
    for (std::size_t k = 0; k < of.size(); ++k) front_points[of[k]] = std::move(got[k]);
  }
  std::mutex svm_m;  // cv::ml::SVM::predict is const but not documented thread-safe
  std::atomic<std::size_t> walls_done{0};
  std::vector<std::vector<std::vector<std::uint8_t>>> under(walls.size());  // per wall, per opening: its cells' labels before
  parallel_for(walls.size(), 0, [&](std::size_t wi) {
    ctx.check_cancel();
    const double tw = now_seconds();
    SurfaceLabels& s = occ.surfaces[walls[wi]];
    WallOpenings& out = res.walls[wi];
    out.surface = s.id;
    const WallImages w = prepare(s, opt);
    std::vector<cv::Vec4i> lines;
    std::vector<Candidate> cands = candidates_of(w, opt, &out, opt.debug_dir.empty() ? nullptr : &lines);
    out.candidates = static_cast<int>(cands.size());
    std::vector<Candidate> acc;
    if (!cands.empty()) {
      std::vector<std::array<float, kOpeningFeatures>> x;
      for (auto& c : cands) x.push_back(c.f);
      cv::Mat X = scaled(x, model.mean, model.sd), raw;
      {
        std::lock_guard<std::mutex> l(svm_m);
        model.svm->predict(X, raw, cv::ml::StatModel::RAW_OUTPUT);
      }
      for (std::size_t i = 0; i < cands.size(); ++i) {
        // OpenCV's raw output is the signed distance with class 1 on the negative side.
        cands[i].decision = -raw.at<float>(static_cast<int>(i));
        cands[i].accepted = cands[i].decision > 0;
      }
    }
    // Door leaves: a rejected floor-reaching gap without points (opening-like, or hidden from
    // the virtual viewpoint: an open leaf shadows its own gap), edged on its sides, with an
    // open leaf at one side is a door; the leaf is recorded on finals too.
    std::vector<WallPoint> wpts = std::move(front_points[wi]);
    std::map<std::pair<int, int>, std::pair<bool, bool>> leaf_memo;  // (x0, x1, height bucket) -> leaf left / right
    auto leaves = [&](const Candidate& c) {
      auto key = std::make_pair(c.x0 * 4096 + c.x1, c.y1 / 10);
      auto it = leaf_memo.find(key);
      if (it != leaf_memo.end()) return it->second;
      const double wd = (c.x1 - c.x0) * w.cell, h = (c.y1 - c.y0) * w.cell;
      const std::pair<bool, bool> r{leaf_at(wpts, c.x0 * w.cell, wd, h, opt.leaf_coverage), leaf_at(wpts, c.x1 * w.cell, wd, h, opt.leaf_coverage)};
      return leaf_memo[key] = r;
    };
    // No origin known: a point-less rectangle with a face standing in front of it (a cabinet,
    // a shelf) is that face's shadow, whatever the virtual viewpoint's rays slipped through.
    Integral front;
    const double fb = 0.1;  // m, bins of the front coverage
    const int fw = static_cast<int>(std::ceil(w.W * w.cell / fb)), fh = static_cast<int>(std::ceil(w.H * w.cell / fb));
    const bool shadows = !wpts.empty() && !s.blocked.data.empty();
    if (shadows) {
      std::vector<std::uint8_t> hit(static_cast<std::size_t>(fw) * fh, 0);
      for (const auto& p : wpts)
        if (p.e >= 0.1 && p.e <= 1.5 && p.u >= 0 && p.v >= 0) {
          const int i = static_cast<int>(p.u / fb), j = static_cast<int>(p.v / fb);
          if (i < fw && j < fh) hit[static_cast<std::size_t>(j) * fw + i] = 1;
        }
      front.build(fw, fh, [&](int x, int y) { return hit[static_cast<std::size_t>(y) * fw + x]; });
    }
    auto shadow = [&](const Candidate& c) {
      const int i0 = static_cast<int>(std::ceil(c.x0 * w.cell / fb)), i1 = static_cast<int>(std::floor(c.x1 * w.cell / fb));
      const int j0 = static_cast<int>(std::ceil(c.y0 * w.cell / fb)), j1 = static_cast<int>(std::floor(c.y1 * w.cell / fb));
      if (i1 <= i0 || j1 <= j0) return false;
      // A tall band with nothing before it between two covered ones lies in neither's shadow
      // from a viewpoint between their heights: a chair before a door and a curtain rail over
      // it hide its bottom and its top, not the gap between. (Covered below only, the band may
      // be the shadow of a cabinet seen from lower down.)
      const int tall = std::max(3, (j1 - j0) / 3);
      bool covered_below = false;
      for (int j = j0, bare = 0; j < j1; ++j) {
        if (front.sum(i0, j, i1, j + 1) <= 0.1 * (i1 - i0)) {
          ++bare;
          continue;
        }
        if (covered_below && bare >= tall) return false;
        covered_below = true, bare = 0;
      }
      if (front.sum(i0, j0, i1, j1) >= opt.shadow_cover * (i1 - i0) * (j1 - j0)) return true;
      // A sieve in front (open shelving: boards across, side panels up, the wall seen
      // between them): something stands before nearly every column and before half the rows
      // of the rectangle. A pipe before a window, a door's own leaf at its side or a table
      // under a sill cover a few columns or no rows of it.
      int cols = 0, rows = 0;
      for (int i = i0; i < i1; ++i) cols += front.sum(i, j0, i + 1, j1) > 0;
      for (int j = j0; j < j1; ++j) rows += front.sum(i0, j, i1, j + 1) > 0;
      return cols >= opt.sieve_cols * (i1 - i0) && rows >= opt.sieve_rows * (j1 - j0);
    };
    // A door has a head: a point-less rectangle from the floor to the wall's top is what a
    // column or a tall cabinet hid from wherever the scanners stood (the virtual viewpoint is
    // not one of them), not a door.
    const int head = static_cast<int>(std::ceil(opt.min_head / w.cell));
    for (auto& c : cands) {
      const bool shade = shadows && (shadow(c) || (c.y0 * w.cell <= opt.door_floor_tolerance && c.y1 > w.H - head));
      if (shade) c.accepted = false;
      // Door-sized (as wide as the narrowest door, 1.6 m high at least), and only without
      // origins: with them the rays already tell a gap from a shadow.
      if (!c.accepted && shadows && !shade && c.y0 == 0 && (c.x1 - c.x0) * w.cell >= 0.6 && c.y1 * w.cell >= 1.6 &&
          c.f[11] + c.f[10] >= 0.85 && c.f[9] <= 0.05 && c.f[14] >= 0.7 && leaf_memo.size() < 400) {
        auto [l, r] = leaves(c);
        if (l || r) c.accepted = true, c.decision = std::max(c.decision, 0.01);
      }
      if (c.accepted) acc.push_back(c);
    }
    out.accepted = static_cast<int>(acc.size());
    std::vector<Candidate> finals;
    if (!acc.empty()) {
      // k from the data: connected groups of candidates overlapping by IoU > 0.5; then k-means on
      // (centre, sqrt(area)) in metres.
      std::vector<int> comp(acc.size(), -1);
      int k = 0;
      for (std::size_t i = 0; i < acc.size(); ++i) {
        if (comp[i] >= 0) continue;
        std::vector<std::size_t> stack = {i};
        comp[i] = k;
        while (!stack.empty()) {
          const std::size_t a = stack.back();
          stack.pop_back();
          for (std::size_t b = 0; b < acc.size(); ++b)
            if (comp[b] < 0 && iou(acc[a], acc[b]) > 0.5) comp[b] = k, stack.push_back(b);
        }
        ++k;
      }
      cv::Mat pts(static_cast<int>(acc.size()), 3, CV_32F), labels, centres;
      for (std::size_t i = 0; i < acc.size(); ++i) {
        const auto& c = acc[i];
        pts.at<float>(static_cast<int>(i), 0) = static_cast<float>((c.x0 + c.x1) / 2.0 * w.cell);
        pts.at<float>(static_cast<int>(i), 1) = static_cast<float>((c.y0 + c.y1) / 2.0 * w.cell);
        pts.at<float>(static_cast<int>(i), 2) = static_cast<float>(std::sqrt(c.f[0]));
      }
      {
        std::lock_guard<std::mutex> l(svm_m);  // cv::theRNG is per thread, but keep k-means runs ordered and seeded
        cv::theRNG().state = 0x5eed;
        cv::kmeans(pts, std::min<int>(k, pts.rows), labels, cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4), 3,
                   cv::KMEANS_PP_CENTERS, centres);
      }
      out.clusters = k;
      std::map<int, std::size_t> best;
      for (std::size_t i = 0; i < acc.size(); ++i) {
        const int l = labels.at<int>(static_cast<int>(i));
        auto it = best.find(l);
        if (it == best.end() || acc[i].score > acc[it->second].score) best[l] = i;
      }
      for (auto& [l, i] : best) finals.push_back(acc[i]);
      for (auto& f : finals) {
        refine(w, f);
        // A door whose lower part hides behind furniture: nothing measured between its
        // bottom and the floor but occlusion means it may reach the floor.
        if (f.y0 > 0) {
          const double below = static_cast<double>(f.x1 - f.x0) * f.y0;
          if (w.occ.sum(f.x0, 0, f.x1, f.y0) < 0.25 * below) f.y0 = 0;
        }
      }
      // No origin known: a floor-reaching rectangle lower than a door is furniture's shadow or
      // a window whose sill it hides, not a door (with origins the rays tell).
      if (shadows)
        finals.erase(std::remove_if(finals.begin(), finals.end(), [&](const Candidate& f) { return f.y0 == 0 && f.y1 * w.cell < opt.door_min_height; }),
                     finals.end());
      // Overlaps: the better one stays.
      std::sort(finals.begin(), finals.end(), [](auto& a, auto& b) { return a.score > b.score; });
      std::vector<Candidate> kept;
      for (auto& f : finals) {
        bool clash = false;
        for (auto& g : kept) clash |= overlaps(f, g);
        if (!clash) kept.push_back(f);
      }
      // Two windows side by side with the same sill and head and a bar between (a mullion, a
      // pipe in front): one window. The other half may have lost its cluster to this one, so
      // every accepted candidate can complete a final.
      const int join = static_cast<int>(std::ceil(0.12 / w.cell)), same = static_cast<int>(std::ceil(0.06 / w.cell));
      std::vector<Candidate> refined = acc;
      for (auto& b : refined) refine(w, b);
      for (auto& A : kept)
        for (const auto& b : refined) {
          // Refined sides may also cross by as much: a fan and a pipe's shadow between the
          // halves give the meeting sides no edge of their own.
          const bool right = std::abs(b.x0 - A.x1) <= join && b.x1 > A.x1, left = std::abs(A.x0 - b.x1) <= join && b.x0 < A.x0;
          if ((right || left) && std::abs(A.y0 - b.y0) <= same && std::abs(A.y1 - b.y1) <= same) {
            bool clash = false;
            for (auto& K : kept) clash |= &K != &A && overlaps(b, K);
            if (clash) continue;
            A.x0 = std::min(A.x0, b.x0), A.x1 = std::max(A.x1, b.x1);
          }
        }
      for (bool merged = true; merged;) {
        merged = false;
        for (std::size_t a = 0; a < kept.size() && !merged; ++a)
          for (std::size_t b = 0; b < kept.size() && !merged; ++b) {
            if (a == b) continue;
            Candidate &A = kept[a], &B = kept[b];
            if (B.x0 >= A.x1 && B.x0 - A.x1 <= join && std::abs(A.y0 - B.y0) <= same && std::abs(A.y1 - B.y1) <= same) {
              A.x1 = B.x1, A.y0 = std::min(A.y0, B.y0), A.y1 = std::max(A.y1, B.y1), A.decision = std::max(A.decision, B.decision);
              kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(b));
              merged = true;
            }
          }
      }
      finals = kept;
      // No origin known: a rectangle holding a strip of measured plane wall at least 15 cm
      // wide over 45 % of its height is two openings with the wall between (two doors 42 cm
      // apart on ScanNet 0451 were one): it splits there, and each side that is still an
      // opening (as wide as opt.min_width, half its cells opening-like) stays. When neither
      // side is, the rectangle stays as it was.
      if (!s.blocked.data.empty()) {
        const int strip = static_cast<int>(std::ceil(0.15 / w.cell)), wmin = static_cast<int>(std::ceil(opt.min_width / w.cell));
        std::vector<Candidate> split;
        for (const auto& f : finals) {
          const int h = f.y1 - f.y0;
          int best0 = -1, best1 = -1;
          for (int x = f.x0 + 1, run0 = -1; x <= f.x1 - 1; ++x) {
            const bool wallcol = x < f.x1 - 1 && w.mwall.sum(x, f.y0, x + 1, f.y1) >= 0.45 * h;
            if (wallcol && run0 < 0) run0 = x;
            if (!wallcol && run0 >= 0) {
              if (x - run0 >= strip && x - run0 > best1 - best0) best0 = run0, best1 = x;
              run0 = -1;
            }
          }
          std::vector<Candidate> parts;
          if (best0 >= 0) {
            Candidate l = f, r = f;
            l.x1 = best0, r.x0 = best1;
            for (const Candidate* p : {&l, &r}) {
              const double a = static_cast<double>(p->x1 - p->x0) * h;
              if (p->x1 - p->x0 >= wmin && w.open_like.sum(p->x0, p->y0, p->x1, p->y1) >= 0.5 * a) parts.push_back(*p);
            }
          }
          if (parts.empty()) parts.push_back(f);
          split.insert(split.end(), parts.begin(), parts.end());
        }
        finals.swap(split);
      }
    }
    // No origin known: an open leaf gives its door. A column between the scan and the door
    // wall hides the gap's far side and its head (merged basements: the door, point-less and
    // hidden over most of its width, had no edge but the hinge's), but the leaf standing at
    // the hinge is seen: as long as the door is wide and as high as it is. Its door is the
    // point-less side of the hinge (no plane wall, no points on it), unless something stands
    // in front of it (a cabinet's sides are no leaves) or another opening holds it already.
    std::vector<std::array<int, 4>> leaf_sized;  // doors whose width and height an open leaf measured: not grown
    if (shadows) {
      // Finals up to the wall's top go below (no head): they hold no leaf's door.
      auto headed = [&](const Candidate& g) { return g.y1 <= w.H - head; };
      std::vector<WallPoint> byu = wpts;
      std::sort(byu.begin(), byu.end(), [](const WallPoint& a, const WallPoint& b) { return a.u < b.u; });
      const double wall_top = w.H * w.cell;
      struct Leafed {
        Candidate c;
        int points, hinge;
      };
      std::vector<Leafed> found;
      for (int x = 2; x + 2 <= w.W; ++x) {
        const double at = x * w.cell;
        auto lo = std::lower_bound(byu.begin(), byu.end(), at - 0.05, [](const WallPoint& p, double u) { return p.u < u; });
        auto hi = std::upper_bound(lo, byu.end(), at + 0.05, [](double u, const WallPoint& p) { return u < p.u; });
        LeafFace lf;
        if (hi - lo < 20 || !measure_leaf(std::vector<WallPoint>(lo, hi), opt.leaf_coverage, 0.6, 1.4, opt.door_min_height, wall_top, lf) ||
            lf.top > wall_top - opt.min_head)
          continue;
        const int span = static_cast<int>(std::lround(lf.length / w.cell)), y1 = std::min(w.H, static_cast<int>(std::lround(lf.top / w.cell)));
        Candidate best;
        double best_wall = 2;
        for (int side : {-1, 1}) {
          Candidate cd;
          cd.x0 = side < 0 ? x - span : x, cd.x1 = side < 0 ? x : x + span, cd.y0 = 0, cd.y1 = y1;
          if (cd.x0 < 0 || cd.x1 > w.W) continue;
          const double a = static_cast<double>(cd.x1 - cd.x0) * y1;
          const double wall = w.wall.sum(cd.x0, 0, cd.x1, y1) / a, occ = w.occ.sum(cd.x0, 0, cd.x1, y1) / a;
          const double gap = (w.emp.sum(cd.x0, 0, cd.x1, y1) + w.occl.sum(cd.x0, 0, cd.x1, y1)) / a;
          if (occ > 0.05 || gap < 0.85 || wall >= best_wall || shadow(cd)) continue;
          best = cd, best_wall = wall;
        }
        if (best_wall > 1) continue;
        features(w, best, side_v(w, best.x0, 0, y1), side_v(w, best.x1, 0, y1), 1.0, side_h(w, y1, best.x0, best.x1));
        best.accepted = true, best.decision = 0.01;
        found.push_back({best, lf.points, x});
      }
      // The hinge where most of the leaf is seen; the columns beside it see the same leaf.
      std::stable_sort(found.begin(), found.end(), [](const Leafed& a, const Leafed& b) { return a.points > b.points; });
      // A door found at the leaf's hinge that the leaf's length belies (the column's shadow
      // joined to the gap: 1.4-1.7 m "doors" beside a 0.9 m leaf) is that door measured worse.
      std::vector<Candidate> added;
      const int near = std::max(2, static_cast<int>(std::lround(0.15 / w.cell)));
      for (const auto& l : found) {
        bool clash = false;
        std::vector<std::size_t> belied;
        for (std::size_t k = 0; k < finals.size(); ++k) {
          const Candidate& g = finals[k];
          if (!overlaps(l.c, g)) continue;
          const bool at_hinge = g.y0 == 0 && (std::abs(g.x0 - l.hinge) <= near || std::abs(g.x1 - l.hinge) <= near);
          const double wl = l.c.x1 - l.c.x0;
          if (at_hinge && std::fabs((g.x1 - g.x0) - wl) > 0.25 * wl) belied.push_back(k);
          else clash |= headed(g);
        }
        for (const auto& g : added) clash |= overlaps(l.c, g);
        if (clash) continue;
        for (auto k = belied.rbegin(); k != belied.rend(); ++k) finals.erase(finals.begin() + static_cast<std::ptrdiff_t>(*k));
        added.push_back(l.c);
      }
      finals.insert(finals.end(), added.begin(), added.end());
      for (const auto& a : added) leaf_sized.push_back({a.x0, a.x1, a.y0, a.y1});
      // A closed leaf: points a few cm behind the plane from the floor to under the head.
      // Where part of it lies in a column's shadow its hidden side has no edge to stop a
      // candidate at (hidden and recessed cells differ by a few grey levels): the seen part
      // of the leaf, bridged over the hidden cells between its samples (up to 10 cm: 6 cm
      // samples on 3 cm cells leave gaps of 2-3 cells), is the door as far as it was seen.
      const int bridge = std::max(2, static_cast<int>(std::lround(0.1 / w.cell)));
      auto recessed = [&](int x, int y) {
        const float d = depth_at(w, x, y);
        return !std::isnan(d) && d <= -0.025f;
      };
      std::vector<int> comp(static_cast<std::size_t>(w.W) * w.H, -1);
      int ncomp = 0;
      for (int y0 = 0; y0 < w.H; ++y0)
        for (int x0 = 0; x0 < w.W; ++x0) {
          if (!recessed(x0, y0) || comp[static_cast<std::size_t>(y0) * w.W + x0] >= 0) continue;
          Candidate b;
          b.x0 = b.x1 = x0, b.y0 = b.y1 = y0;
          std::vector<std::pair<int, int>> stack = {{x0, y0}};
          comp[static_cast<std::size_t>(y0) * w.W + x0] = ncomp;
          while (!stack.empty()) {
            const auto [x, y] = stack.back();
            stack.pop_back();
            b.x0 = std::min(b.x0, x), b.x1 = std::max(b.x1, x), b.y0 = std::min(b.y0, y), b.y1 = std::max(b.y1, y);
            for (int dy = -bridge; dy <= bridge; ++dy)
              for (int dx = -bridge; dx <= bridge; ++dx) {
                const int xx = x + dx, yy = y + dy;
                if (xx < 0 || yy < 0 || xx >= w.W || yy >= w.H || !recessed(xx, yy)) continue;
                int& k = comp[static_cast<std::size_t>(yy) * w.W + xx];
                if (k < 0) k = ncomp, stack.push_back({xx, yy});
              }
          }
          ++ncomp;
          b.x1 += 1, b.y1 += 1;
          if (b.y0 * w.cell > opt.door_floor_tolerance || b.y1 * w.cell < opt.door_min_height || b.y1 > w.H - head ||
              (b.x1 - b.x0) * w.cell < 0.1)
            continue;
          b.y0 = 0;
          int rec = 0;
          for (int y = 0; y < b.y1; ++y)
            for (int x = b.x0; x < b.x1; ++x) rec += recessed(x, y);
          if (rec < 0.1 * (b.x1 - b.x0) * b.y1) continue;
          // Seen up to hidden cells on one side (the column's shadow), the leaf runs on in them
          // by as much as nobody saw: it is taken as wide as the narrowest common door.
          auto hidden_col = [&](int x) { return x >= 0 && x < w.W && w.occl.sum(x, 0, x + 1, b.y1) >= 0.8 * b.y1; };
          const bool hl = hidden_col(b.x0 - 1), hr = hidden_col(b.x1);
          const int want = static_cast<int>(std::lround(opt.door_hidden_width / w.cell));
          if (b.x1 - b.x0 < want && hl != hr) {
            Candidate e = b;
            if (hl) e.x0 = std::max(0, b.x1 - want);
            else e.x1 = std::min(w.W, b.x0 + want);
            const int a0 = hl ? e.x0 : b.x1, a1 = hl ? b.x0 : e.x1;
            if (a1 > a0 && w.occl.sum(a0, 0, a1, b.y1) >= 0.85 * (a1 - a0) * b.y1) b = e;
          }
          if ((b.x1 - b.x0) * w.cell < opt.min_width) continue;
          const double a = static_cast<double>(b.x1 - b.x0) * b.y1;
          const double wall = w.wall.sum(b.x0, 0, b.x1, b.y1) / a;
          if (wall > 0.1 || shadow(b)) continue;
          // A floor-reaching final sharing the leaf's seen side but far wider (the shadow joined
          // to the door: 1.8-2 m "doors" from the wall's end) is that door measured worse.
          bool clash = false;
          std::vector<std::size_t> belied;
          for (std::size_t k = 0; k < finals.size(); ++k) {
            const Candidate& g = finals[k];
            if (!headed(g) || !overlaps(b, g)) continue;
            const bool same_side = hl != hr && (hl ? std::abs(g.x1 - b.x1) : std::abs(g.x0 - b.x0)) <= near;
            if (same_side && g.y0 == 0 && (g.x1 - g.x0) > 1.25 * (b.x1 - b.x0)) belied.push_back(k);
            else clash = true;
          }
          if (clash) continue;
          for (auto k = belied.rbegin(); k != belied.rend(); ++k) finals.erase(finals.begin() + static_cast<std::ptrdiff_t>(*k));
          features(w, b, side_v(w, b.x0, 0, b.y1), side_v(w, b.x1, 0, b.y1), 1.0, side_h(w, b.y1, b.x0, b.x1));
          b.accepted = true, b.decision = 0.01;
          finals.push_back(b);
        }
    }
    std::sort(finals.begin(), finals.end(), [](auto& a, auto& b) { return a.x0 < b.x0; });
    const double c = w.cell;
    auto world = [&](double u, double v) {
      return std::array<double, 3>{s.grid.origin[0] + u * s.grid.u[0] + v * s.grid.v[0], s.grid.origin[1] + u * s.grid.u[1] + v * s.grid.v[1],
                                   s.grid.origin[2] + u * s.grid.u[2] + v * s.grid.v[2]};
    };
    for (auto& f : finals) {
      // Grow each side over strips that are still mostly empty (a cell or two the edge
      // image put on the wrong side), at most 3 cells.
      auto strip_empty = [&](int x0, int y0, int x1, int y1) {
        const double a = static_cast<double>(x1 - x0) * (y1 - y0);
        return a > 0 && x0 >= 0 && y0 >= 0 && x1 <= w.W && y1 <= w.H && w.emp.sum(x0, y0, x1, y1) >= 0.5 * a;
      };
      const bool sized = std::find(leaf_sized.begin(), leaf_sized.end(), std::array<int, 4>{f.x0, f.x1, f.y0, f.y1}) != leaf_sized.end();
      for (int k = 0; k < 3 && !sized && strip_empty(f.x0 - 1, f.y0, f.x0, f.y1); ++k) --f.x0;
      for (int k = 0; k < 3 && !sized && strip_empty(f.x1, f.y0, f.x1 + 1, f.y1); ++k) ++f.x1;
      for (int k = 0; k < 3 && f.y0 > 0 && strip_empty(f.x0, f.y0 - 1, f.x1, f.y0); ++k) --f.y0;
      for (int k = 0; k < 3 && !sized && strip_empty(f.x0, f.y1, f.x1, f.y1 + 1); ++k) ++f.y1;
      const double floor_at_grid = floor_z[walls[wi]] - s.grid.origin[2];  // the grid starts at the wall's floor corner
      // A door seen from scanners above it: the floor on both sides of the wall, seen through
      // the gap within the occupancy distance of the face, fills the opening's bottom 10-15 cm,
      // which then looks like a sill. Those points lie off the plane (or only rays' hits past
      // it mark the cells); a real sill's points lie on it.
      const int yf = std::max(0, static_cast<int>(std::lround(std::max(0.0, floor_at_grid) / c)));
      if (f.y0 > yf && (f.y0 - yf) * c <= 2 * opt.door_floor_tolerance + 0.1) {
        int occupied = 0, off = 0;
        for (int y = yf; y < f.y0; ++y)
          for (int x = f.x0; x < f.x1; ++x) {
            const int row = s.labels.height - 1 - y;
            if (s.labels.at(x, row) != static_cast<std::uint8_t>(CellLabel::occupied)) continue;
            ++occupied;
            const float d = s.depth.at(x, row);
            off += std::isnan(d) || std::fabs(d) > 0.015f;  // NaN: occupied by a ray's hit past the plane, no point on it
          }
        if (occupied > 0 && off >= 0.6 * occupied) f.y0 = yf;
      }
      // No origin known, no head, no opening: floor to top is a column's shadow (above), and a
      // point-less band up to the wall's top is where the scan stopped short of the ceiling
      // (ScanNet 0451's sweeps end 0.4-0.5 m under it: cabinet tops and wall tops became
      // "windows"), not a window: a window has wall above it too.
      if (shadows && f.y1 > w.H - head) continue;
      Opening o;
      o.u0 = f.x0 * c, o.u1 = f.x1 * c, o.v0 = f.y0 * c, o.v1 = f.y1 * c;
      o.width = o.u1 - o.u0, o.height = o.v1 - o.v0;
      o.sill = std::max(0.0, o.v0 - std::max(0.0, floor_at_grid));
      o.kind = o.v0 <= opt.door_floor_tolerance ? "door" : "window";
      if (o.kind == "door") o.sill = 0;
      o.confidence = 1.0 / (1.0 + std::exp(-2.0 * f.decision));
      if (o.kind == "door" && !wpts.empty()) {
        Candidate g = f;
        g.y0 = 0;
        auto [l, r] = leaves(g);
        o.leaf = l ? "left" : r ? "right" : "";
        if (!o.leaf.empty()) o.confidence = std::max(o.confidence, 0.9);
      }
      o.corners = {world(o.u0, o.v0), world(o.u0, o.v1), world(o.u1, o.v1), world(o.u1, o.v0)};
      out.openings.push_back(o);
      // Relabel: every cell of the opening is opening (a closed leaf, a mullion or a fan
      // inside it included), so nothing is inpainted there. What was there is kept until the
      // through-the-wall check (below) has passed it.
      auto& was = under[wi].emplace_back();  // kept only where a wall's other face is known
      for (int y = f.y0; y < f.y1; ++y)
        for (int x = f.x0; x < f.x1; ++x) {
          std::uint8_t& l = s.labels.at(x, s.labels.height - 1 - y);
          if (!opposite.empty()) was.push_back(l);
          if (l != static_cast<std::uint8_t>(CellLabel::none)) l = kOpening;
        }
    }
    // Every other empty cell is missing data: the inpainting mask (unobserved when no
    // viewpoint is known: nobody's ray says it is hidden).
    const std::uint8_t missing = missing_label(s);
    for (auto& l : s.labels.data)
      if (l == kEmpty) l = missing;
    if (!opt.debug_dir.empty()) debug_images(opt.debug_dir, s.id, w, lines, cands, finals);
    out.seconds = now_seconds() - tw;
    ctx.progress("openings.svm", 100.0 * ++walls_done / static_cast<double>(walls.size()));  // from the workers: receivers serialize
  });
  // Floors and ceilings have no openings: their empty cells are missing data as well.
  for (auto& s : occ.surfaces)
    if (s.kind != "wall")
      for (auto& l : s.labels.data)
        if (l == kEmpty) l = missing_label(s);
  // Through the wall: where the other face is seen as wall beside its hole, this face's
  // opening is a shadow (an open leaf's at its hinge): trimmed to the hole, or dropped.
  const std::vector<std::vector<ThroughTrim>> trims = through_wall(res, occ, opposite);
  for (std::size_t wi = 0; wi < walls.size(); ++wi)
    for (auto t = trims[wi].rbegin(); t != trims[wi].rend(); ++t) {
      SurfaceLabels& s = occ.surfaces[walls[wi]];
      Opening& o = res.walls[wi].openings[t->opening];
      const double c = s.grid.cell;
      const int x0 = static_cast<int>(std::lround(o.u0 / c)), x1 = static_cast<int>(std::lround(o.u1 / c));
      const int y0 = static_cast<int>(std::lround(o.v0 / c)), y1 = static_cast<int>(std::lround(o.v1 / c));
      const bool drop = t->u1 - t->u0 < opt.min_width;
      const int k0 = drop ? x1 : static_cast<int>(std::lround(t->u0 / c)), k1 = drop ? x1 : static_cast<int>(std::lround(t->u1 / c));
      const std::uint8_t missing = missing_label(s);
      std::size_t i = 0;
      for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x, ++i)
          if (x < k0 || x >= k1) {
            const std::uint8_t l = under[wi][t->opening][i];
            s.labels.at(x, s.labels.height - 1 - y) = l == kEmpty ? missing : l;
          }
      if (drop) {
        res.walls[wi].openings.erase(res.walls[wi].openings.begin() + static_cast<std::ptrdiff_t>(t->opening));
        continue;
      }
      // Corners are linear in u along the bottom and top edges.
      const auto at = [&](const std::array<double, 3>& p, const std::array<double, 3>& q, double u) {
        const double f = (u - o.u0) / (o.u1 - o.u0);
        return std::array<double, 3>{p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1]), p[2] + f * (q[2] - p[2])};
      };
      const auto bl = o.corners[0], tl = o.corners[1], tr = o.corners[2], br = o.corners[3];
      o.corners = {at(bl, br, t->u0), at(tl, tr, t->u0), at(tl, tr, t->u1), at(bl, br, t->u1)};
      o.u0 = t->u0, o.u1 = t->u1, o.width = o.u1 - o.u0;
    }
  int no = 0;
  for (auto& w : res.walls) {
    res.summary.candidates += w.candidates, res.summary.accepted += w.accepted;
    for (auto& o : w.openings) o.id = "O" + std::to_string(++no);
  }
  res.summary.openings = no;
  // Fractions after relabeling.
  for (auto& s : occ.surfaces) update_fractions(s);
  res.summary.seconds = now_seconds() - t0;
  return res;
}

OpeningsResult detect_openings(OcclusionResult& occ, const RoomModel& room, const OpeningOptions& opt, const Context& ctx,
                               const PointCloud* cloud) {
  std::unique_ptr<CloudPoints> pts(cloud ? new CloudPoints(*cloud) : nullptr);
  OpeningsResult r = detect_openings(occ, std::vector<double>(occ.surfaces.size(), room.floor_z), opt, ctx, pts.get());
  if (pts) {
    DoorLeaves leaves(r, occ, opt, pts->offset());
    if (!leaves.empty()) pts->for_each([&](const PointChunk& c) { leaves.add(c); });
    leaves.apply(r);
  }
  return r;
}

// With origins the points in front only name a door's leaf: those near the doors' sides are
// enough. All of a corridor wall's 4 m in front held 250 MB on the storey benchmark.
struct DoorLeaves::Impl {
  struct Door {
    std::size_t wall, opening, query;
    int x0, x1, y1;
    double cell;
  };
  std::vector<Door> doors;
  std::vector<WallQuery> qs;
  std::vector<std::vector<WallPoint>> pts;
  double coverage = 0.5;
  Vec3d offset;
};

DoorLeaves::DoorLeaves(const OpeningsResult& ops, const OcclusionResult& occ, const OpeningOptions& opt, const Vec3d& offset) : d_(new Impl) {
  d_->coverage = opt.leaf_coverage, d_->offset = offset;
  const double reach = std::min(opt.max_width * 2.2, 4.0);
  for (std::size_t w = 0; w < ops.walls.size(); ++w) {
    const SurfaceLabels* s = nullptr;
    for (auto& x : occ.surfaces)
      if (x.id == ops.walls[w].surface) s = &x;
    if (!s || !s->blocked.data.empty()) continue;  // no origin: detect_openings had the points
    const double c = s->grid.cell;
    std::vector<std::pair<double, double>> keep;
    for (std::size_t o = 0; o < ops.walls[w].openings.size(); ++o) {
      const Opening& op = ops.walls[w].openings[o];
      if (op.kind != "door") continue;
      const int x0 = static_cast<int>(std::lround(op.u0 / c)), x1 = static_cast<int>(std::lround(op.u1 / c)), y1 = static_cast<int>(std::lround(op.v1 / c));
      d_->doors.push_back({w, o, d_->qs.size(), x0, x1, y1, c});
      keep.push_back({x0 * c - 0.07, x0 * c + 0.07}), keep.push_back({x1 * c - 0.07, x1 * c + 0.07});
    }
    if (!keep.empty()) d_->qs.push_back({s, reach, keep, false});
  }
}

DoorLeaves::~DoorLeaves() = default;
bool DoorLeaves::empty() const { return d_->qs.empty(); }

namespace {
// A source of one chunk: the gatherer's pass over what the caller's pass hands in.
class OneChunk : public PointSource {
 public:
  OneChunk(const PointChunk& c, const Vec3d& off) : c_(c), off_(off) {}
  std::size_t size() const override { return c_.n; }
  const Vec3d& offset() const override { return off_; }
  const std::vector<std::size_t>& scan_starts() const override { return none_; }
  void for_each(const std::function<void(const PointChunk&)>& f) const override { f(c_); }
  std::pair<std::array<float, 3>, std::array<float, 3>> bounds_local() const override { return {}; }

 private:
  const PointChunk& c_;
  Vec3d off_;
  std::vector<std::size_t> none_;
};
}  // namespace

void DoorLeaves::add(const PointChunk& c) {
  if (d_->qs.empty()) return;
  auto got = wall_points(OneChunk(c, d_->offset), d_->qs);
  d_->pts.resize(d_->qs.size());
  for (std::size_t k = 0; k < got.size(); ++k) d_->pts[k].insert(d_->pts[k].end(), got[k].begin(), got[k].end());
}

void DoorLeaves::apply(OpeningsResult& ops) const {
  d_->pts.resize(d_->qs.size());
  for (const auto& d : d_->doors) {
    const std::vector<WallPoint>& pts = d_->pts[d.query];
    if (pts.empty()) continue;
    Opening& o = ops.walls[d.wall].openings[d.opening];
    const double wd = (d.x1 - d.x0) * d.cell, h = d.y1 * d.cell;
    const bool l = leaf_at(pts, d.x0 * d.cell, wd, h, d_->coverage), r = leaf_at(pts, d.x1 * d.cell, wd, h, d_->coverage);
    o.leaf = l ? "left" : r ? "right" : "";
    if (!o.leaf.empty()) o.confidence = std::max(o.confidence, 0.9);
  }
}

TrainReport train_opening_svm(const std::vector<std::array<float, kOpeningFeatures>>& x, const std::vector<int>& y, std::uint64_t seed,
                              const std::string& path) {
  if (x.empty()) throw InputError("train: no candidates to learn from");
  TrainReport rep;
  rep.samples = static_cast<int>(x.size());
  rep.positives = static_cast<int>(std::count(y.begin(), y.end(), 1));
  if (rep.positives == 0 || rep.positives == rep.samples) throw InputError("train: need both positive and negative candidates");
  std::vector<double> mean(kOpeningFeatures, 0), sd(kOpeningFeatures, 0);
  for (auto& r : x)
    for (int k = 0; k < kOpeningFeatures; ++k) mean[k] += r[k];
  for (auto& m : mean) m /= x.size();
  for (auto& r : x)
    for (int k = 0; k < kOpeningFeatures; ++k) sd[k] += (r[k] - mean[k]) * (r[k] - mean[k]);
  for (auto& s : sd) s = std::max(std::sqrt(s / x.size()), 1e-6);
  cv::Mat X = scaled(x, mean, sd), Y(static_cast<int>(y.size()), 1, CV_32S);
  for (std::size_t i = 0; i < y.size(); ++i) Y.at<int>(static_cast<int>(i)) = y[i];
  auto svm = cv::ml::SVM::create();
  svm->setType(cv::ml::SVM::C_SVC);
  svm->setKernel(cv::ml::SVM::RBF);
  svm->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, 20000, 1e-6));
  cv::theRNG().state = seed;  // the k-fold split
  auto data = cv::ml::TrainData::create(X, cv::ml::ROW_SAMPLE, Y);
  using G = cv::ml::SVM;
  svm->trainAuto(data, 5, G::getDefaultGrid(G::C), G::getDefaultGrid(G::GAMMA), G::getDefaultGrid(G::P), G::getDefaultGrid(G::NU),
                 G::getDefaultGrid(G::COEF), G::getDefaultGrid(G::DEGREE), true);
  rep.c = svm->getC(), rep.gamma = svm->getGamma();
  cv::Mat pred;
  svm->predict(X, pred);
  int ok = 0;
  for (int i = 0; i < pred.rows; ++i) ok += static_cast<int>(pred.at<float>(i)) == y[i];
  rep.cv_accuracy = static_cast<double>(ok) / pred.rows;  // training accuracy of the chosen model
  cv::FileStorage fs(path + ".tmp.yml", cv::FileStorage::WRITE);
  fs << "format" << "roomtrace.openings_svm/1";
  fs << "features" << kOpeningFeatures;
  fs << "mean" << mean << "sd" << sd;
  fs << "svm" << "{";
  svm->write(fs);
  fs << "}";
  fs.release();
  std::filesystem::rename(path + ".tmp.yml", path);
  return rep;
}

}  // namespace roomtrace
