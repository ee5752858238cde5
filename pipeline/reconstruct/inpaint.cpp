#include "pipeline/reconstruct/inpaint.hpp"
#include "pipeline/reconstruct/fill_depth.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "pipeline/core/error.hpp"
#include "pipeline/core/parallel.hpp"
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
  PointCloud out;
  out.set_offset(full.offset());
  std::vector<float> lab, surf, src;
  reconstruct_surfaces(full, occ, opt, sum, [&](const Vec3d& w, const float* v) {
    out.add_world(w[0], w[1], w[2]);
    lab.push_back(v[0]), surf.push_back(v[1]), src.push_back(v[2]);
  }, ctx);
  out.attribute("label").data = std::move(lab);
  out.attribute("surface").data = std::move(surf);
  out.attribute("source").data = std::move(src);
  return out;
}

void reconstruct_surfaces(const PointCloud& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                          const ReconstructEmit& emit, const Context& ctx) {
  reconstruct_surfaces(CloudPoints(full), occ, opt, sum, emit, ctx, nullptr);
}

std::size_t spread_step(std::size_t points) { return std::max<std::size_t>(1, points / 2000000); }

void add_strided(const PointChunk& c, std::size_t step, PointCloud& sample) {
  for (std::size_t i = (c.first + step - 1) / step * step; i < c.first + c.n; i += step) {
    const float* p = c.xyz + 3 * (i - c.first);
    std::copy_n(p, 3, sample.grow(1));
  }
}

void reconstruct_surfaces(const PointSource& full, const OcclusionResult& occ, const InpaintOptions& opt, InpaintSummary& sum,
                          const ReconstructEmit& emit, const Context& ctx, const PointCloud* spread_sample,
                          const std::function<void(const PointChunk&)>& also, const ReconstructRecords* records) {
  opt.check();
  const double t0 = now_seconds();
  auto add = [&](const Vec3d& world, float l, float s, float so) {
    const float v[3] = {l, s, so};
    emit(world, v);
  };
  std::mt19937_64 rng(opt.random_seed);
  const std::size_t ns = occ.surfaces.size();
  auto in_surface = [&](std::size_t k, const Vec3d& p, std::uint8_t& lab) {
    const SurfaceLabels& s = occ.surfaces[k];
    const auto& g = s.grid;
    const double q[3] = {p[0] - g.origin[0], p[1] - g.origin[1], p[2] - g.origin[2]};
    const double su = (q[0] * g.u[0] + q[1] * g.u[1] + q[2] * g.u[2]) / g.cell, sv = (q[0] * g.v[0] + q[1] * g.v[1] + q[2] * g.v[2]) / g.cell;
    if (su < 0 || sv < 0 || su >= g.width || sv >= g.height) return false;
    lab = s.labels.at(static_cast<int>(su), g.height - 1 - static_cast<int>(sv));
    return lab != static_cast<std::uint8_t>(CellLabel::none) && lab != static_cast<std::uint8_t>(CellLabel::opening);
  };
  auto plane_dist = [&](std::size_t k, const Vec3d& p) {
    const SurfaceLabels& s = occ.surfaces[k];
    const auto& g = s.grid;
    return s.normal[0] * (p[0] - g.origin[0]) + s.normal[1] * (p[1] - g.origin[1]) + s.normal[2] * (p[2] - g.origin[2]);
  };
  // The surfaces near each 1 m plan cell (their grid rectangles padded by `pad`): a point
  // is tested against those only, so a storey's ~100 surfaces cost two passes over the
  // cloud, not two per surface (22 s of the storey benchmark's 96 s before).
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  std::vector<std::array<double, 6>> box(ns);
  for (std::size_t k = 0; k < ns; ++k) {
    const auto& g = occ.surfaces[k].grid;
    auto& b = box[k];
    b = {1e300, 1e300, 1e300, -1e300, -1e300, -1e300};
    for (int c = 0; c < 4; ++c)
      for (int i = 0; i < 3; ++i) {
        const double v = g.origin[i] + (c & 1 ? g.width * g.cell * g.u[i] : 0.0) + (c & 2 ? g.height * g.cell * g.v[i] : 0.0);
        b[i] = std::min(b[i], v), b[i + 3] = std::max(b[i + 3], v);
      }
    x0 = std::min(x0, b[0]), y0 = std::min(y0, b[1]), x1 = std::max(x1, b[3]), y1 = std::max(y1, b[4]);
  }
  const double pc = 1.0;
  const int gw = ns ? static_cast<int>(std::ceil((x1 - x0) / pc)) + 3 : 0, gh = ns ? static_cast<int>(std::ceil((y1 - y0) / pc)) + 3 : 0;
  std::vector<std::vector<std::uint32_t>> near;
  auto index = [&](double pad) {
    near.assign(static_cast<std::size_t>(gw) * gh, {});
    for (std::size_t k = 0; k < ns; ++k) {
      const auto& b = box[k];
      const int i0 = static_cast<int>(std::floor((b[0] - pad - x0) / pc)) + 1, i1 = static_cast<int>(std::floor((b[3] + pad - x0) / pc)) + 1;
      const int j0 = static_cast<int>(std::floor((b[1] - pad - y0) / pc)) + 1, j1 = static_cast<int>(std::floor((b[4] + pad - y0) / pc)) + 1;
      for (int j = std::max(0, j0); j <= std::min(gh - 1, j1); ++j)
        for (int i = std::max(0, i0); i <= std::min(gw - 1, i1); ++i) near[static_cast<std::size_t>(j) * gw + i].push_back(static_cast<std::uint32_t>(k));
    }
  };
  static const std::vector<std::uint32_t> none;
  auto near_of = [&](const Vec3d& p) -> const std::vector<std::uint32_t>& {
    const int i = static_cast<int>(std::floor((p[0] - x0) / pc)) + 1, j = static_cast<int>(std::floor((p[1] - y0) / pc)) + 1;
    if (i < 0 || j < 0 || i >= gw || j >= gh) return none;
    return near[static_cast<std::size_t>(j) * gw + i];
  };
  // Spread of the measured surface: 1.4826 x the median absolute distance of the points
  // within 3 cm of the plane (the depth image keeps only each cell's nearest point, which
  // would understate it).
  std::vector<std::vector<float>> ds(ns);
  index(0.03);
  PointCloud own;
  if (!spread_sample) {
    own.set_offset(full.offset());
    full.for_each([&](const PointChunk& c) { add_strided(c, spread_step(full.size()), own); });
    spread_sample = &own;
  }
  {
    // On every core over parts of the sample, each part's distances appended in part order
    // (the order of one thread).
    const int nt = thread_count(0);
    const std::size_t n = spread_sample->size(), per = (n + nt - 1) / nt;
    std::vector<std::vector<std::vector<float>>> part(static_cast<std::size_t>(nt), std::vector<std::vector<float>>(ns));
    parallel_for(static_cast<std::size_t>(nt), nt, [&](std::size_t t) {
      std::vector<std::vector<float>>& mine = part[t];
      for (std::size_t i = t * per, end = std::min(n, (t + 1) * per); i < end; ++i) {
        const Vec3d p = spread_sample->world(i);
        for (auto k : near_of(p)) {
          const double e = plane_dist(k, p);
          std::uint8_t l;
          if (std::fabs(e) < 0.03 && in_surface(k, p, l) && l == static_cast<std::uint8_t>(CellLabel::occupied)) mine[k].push_back(static_cast<float>(e));
        }
      }
    });
    for (std::size_t k = 0; k < ns; ++k)
      for (auto& mine : part) ds[k].insert(ds[k].end(), mine[k].begin(), mine[k].end()), std::vector<float>().swap(mine[k]);
  }
  std::vector<double> sigma(ns, 0.003), band(ns);
  double pad = 0.03;
  for (std::size_t k = 0; k < ns; ++k) {
    auto& d = ds[k];
    if (d.size() > 50) {
      std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
      const float med = d[d.size() / 2];
      for (auto& v : d) v = std::fabs(v - med);
      std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
      sigma[k] = std::max(1e-4, 1.4826 * d[d.size() / 2]);
    }
    std::vector<float>().swap(d);
    sum.sigma.push_back({occ.surfaces[k].id, sigma[k]});
    band[k] = opt.keep_band > 0 ? opt.keep_band : std::max(0.01, 3 * sigma[k]);
    pad = std::max(pad, band[k]);
  }
  // Measured points: near the plane, inside the surface, not in an opening, clutter gone.
  index(pad);
  const Vec3d& off = full.offset();
  // The same tests as plane_dist and in_surface on the chunks' local coordinates: each
  // surface's plane and grid axes with the offset folded into their constants (the pass
  // tests every point against two to four surfaces; a storey's pass makes billions of these).
  struct Local {
    double n[4], u[4], v[4];  // dot with (x, y, z, 1); u and v in cells
    double band;
    int W, H, stride;
    const std::uint8_t* lab;
  };
  std::vector<Local> loc(ns);
  for (std::size_t k = 0; k < ns; ++k) {
    const SurfaceLabels& s = occ.surfaces[k];
    const auto& g = s.grid;
    const double d[3] = {off[0] - g.origin[0], off[1] - g.origin[1], off[2] - g.origin[2]};
    Local& L = loc[k];
    for (int i = 0; i < 3; ++i) L.n[i] = s.normal[i], L.u[i] = g.u[i] / g.cell, L.v[i] = g.v[i] / g.cell;
    L.n[3] = s.normal[0] * d[0] + s.normal[1] * d[1] + s.normal[2] * d[2];
    L.u[3] = (g.u[0] * d[0] + g.u[1] * d[1] + g.u[2] * d[2]) / g.cell;
    L.v[3] = (g.v[0] * d[0] + g.v[1] * d[1] + g.v[2] * d[2]) / g.cell;
    L.band = band[k], L.W = g.width, L.H = g.height, L.stride = s.labels.width, L.lab = s.labels.data.data();
  }
  const double nx0 = off[0] - x0, ny0 = off[1] - y0;  // plan index of a local point: floor((q + off - x0) / pc) + 1
  // Progress: the measured points' pass 0-30 %, then each surface's inpainting to 100 %.
  const double total = static_cast<double>(std::max<std::size_t>(1, full.size()));
  // The tests run on every core over parts of each chunk; the kept points are then emitted
  // in the chunk's order (the file is the same whatever the threads). Encoded records are
  // handed to the file by one job of the next chunk's pass (in order: one job does it), so
  // their copy overlaps the tests instead of holding the other cores back between chunks.
  const int nt = thread_count(0);
  struct Kept {
    std::uint32_t j, k;  // point of the chunk, surface
  };
  // More parts than threads: the handing-over job takes a core's share meanwhile.
  const std::size_t np = records ? 2 * static_cast<std::size_t>(nt) : static_cast<std::size_t>(nt);
  std::vector<std::vector<Kept>> kept(2 * np);  // two sets: this chunk's and the last one's
  std::vector<std::vector<char>> encoded(records ? 2 * np : 0);
  std::vector<float> kind(ns);
  for (std::size_t k = 0; k < ns; ++k) kind[k] = kind_label(occ.surfaces[k].kind);
  // A measured point's values are its surface's: with float coordinates first, each
  // surface's record tail is encoded once and copied after the point's three floats (the
  // general encoder per point was a tenth of the job's CPU on `large`). The same bytes.
  const bool tails = records && records->float_xyz && records->bytes >= 12;
  std::vector<char> tail(tails ? ns * records->bytes : 0);
  for (std::size_t k = 0; tails && k < ns; ++k) {
    const float v[3] = {kind[k], static_cast<float>(k), 0.f};
    records->encode(Vec3d{0, 0, 0}, v, tail.data() + k * records->bytes);
  }
  std::size_t chunk_no = 0;
  bool pending = false;  // the last chunk's records wait in set (chunk_no - 1) & 1
  auto hand_over = [&](std::size_t set) {
    for (std::size_t t = set * np; t < (set + 1) * np; ++t) records->append(encoded[t].data(), kept[t].size());
  };
  full.for_each([&](const PointChunk& c) {
    ctx.check_cancel();
    ctx.progress("reconstruct.inpaint", 30.0 * static_cast<double>(c.first) / total);
    const std::size_t per = (c.n + np - 1) / np, set = chunk_no & 1;
    parallel_for(np + 2, nt, [&](std::size_t job) {
      if (job == 0) {
        if (also) also(c);
        return;
      }
      if (job == 1) {
        if (pending) hand_over(set ^ 1);
        return;
      }
      const std::size_t part = job - 2;
      std::vector<Kept>& out = kept[set * np + part];
      out.clear();
      for (std::size_t j = part * per, e = std::min(c.n, (part + 1) * per); j < e; ++j) {
        const float* q = c.xyz + 3 * j;
        const double x = q[0], y = q[1], z = q[2];
        const int pi = static_cast<int>(std::floor((x + nx0) / pc)) + 1, pj = static_cast<int>(std::floor((y + ny0) / pc)) + 1;
        if (pi < 0 || pj < 0 || pi >= gw || pj >= gh) continue;
        for (auto k : near[static_cast<std::size_t>(pj) * gw + pi]) {
          const Local& L = loc[k];
          if (std::fabs(L.n[0] * x + L.n[1] * y + L.n[2] * z + L.n[3]) > L.band) continue;
          const double su = L.u[0] * x + L.u[1] * y + L.u[2] * z + L.u[3], sv = L.v[0] * x + L.v[1] * y + L.v[2] * z + L.v[3];
          if (su < 0 || sv < 0 || su >= L.W || sv >= L.H) continue;
          const std::uint8_t l = L.lab[static_cast<std::size_t>(L.H - 1 - static_cast<int>(sv)) * L.stride + static_cast<int>(su)];
          if (l == static_cast<std::uint8_t>(CellLabel::none) || l == static_cast<std::uint8_t>(CellLabel::opening)) continue;
          out.push_back({static_cast<std::uint32_t>(j), k});
        }
      }
      if (!records) return;
      std::vector<char>& bytes = encoded[set * np + part];
      bytes.resize(out.size() * records->bytes);
      char* o = bytes.data();
      const std::size_t rb = records->bytes;
      for (const Kept& h : out) {
        const float* q = c.xyz + 3 * h.j;
        if (tails) {
          const float w[3] = {static_cast<float>(off[0] + q[0]), static_cast<float>(off[1] + q[1]), static_cast<float>(off[2] + q[2])};
          std::memcpy(o, w, 12), std::memcpy(o + 12, tail.data() + h.k * rb + 12, rb - 12);
        } else {
          const float v[3] = {kind[h.k], static_cast<float>(h.k), 0.f};
          records->encode(Vec3d{off[0] + q[0], off[1] + q[1], off[2] + q[2]}, v, o);
        }
        o += rb;
      }
    });
    for (std::size_t t = set * np; t < (set + 1) * np; ++t) {
      const auto& part = kept[t];
      if (!records)
        for (const Kept& h : part) {
          const float* q = c.xyz + 3 * h.j;
          add(Vec3d{off[0] + q[0], off[1] + q[1], off[2] + q[2]}, kind[h.k], static_cast<float>(h.k), 0.f);
        }
      sum.measured += part.size();
    }
    pending = records != nullptr;
    ++chunk_no;
  });
  if (pending) hand_over((chunk_no - 1) & 1);
  std::vector<std::vector<Kept>>().swap(kept);
  std::vector<std::vector<char>>().swap(encoded);
  // Each surface's depth is filled on every core (no random numbers drawn there), then its
  // points are made surface by surface, in order, on this thread.
  std::vector<cv::Mat> masks(ns), fills(ns);  // empty mask: nothing to fill
  parallel_for(ns, 0, [&](std::size_t k) {
    ctx.check_cancel();
    const SurfaceLabels& s = occ.surfaces[k];
    if (s.unseen) return;  // no wall was seen there: filling it would invent one
    const auto& g = s.grid;
    const int W = g.width, H = g.height;
    const double band_k = band[k];
    // Inpaint the occluded cells (and measured-but-empty gap cells) from the measured depth.
    // 16-bit depth (0.1 mm steps around 32768): OpenCV 4.6's float inpainting saturates.
    cv::Mat depth(H, W, CV_16U, cv::Scalar(32768)), mask(H, W, CV_8U, cv::Scalar(0));
    bool any = false;
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        const std::uint8_t l = s.labels.at(c, r);
        const float d = s.depth.at(c, r);
        const bool measured = l == static_cast<std::uint8_t>(CellLabel::occupied) && !std::isnan(d) && std::fabs(d) <= band_k;
        if (measured) depth.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(std::lround(32768 + d * 10000.0));
        if (l == static_cast<std::uint8_t>(CellLabel::occluded) || l == static_cast<std::uint8_t>(CellLabel::unobserved) ||
            (l == static_cast<std::uint8_t>(CellLabel::occupied) && !measured))
          mask.at<std::uint8_t>(r, c) = 255, any = true;
      }
    if (!any) return;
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
    fills[k] = fill_depth(depth, mask, std::max(1.0, opt.radius / g.cell), opt.method);
    masks[k] = mask;
  });
  for (std::size_t k = 0; k < ns; ++k) {
    ctx.check_cancel();
    ctx.progress("reconstruct.inpaint", 30 + 70.0 * k / ns);
    if (masks[k].empty()) continue;
    const SurfaceLabels& s = occ.surfaces[k];
    const auto& g = s.grid;
    const int W = g.width, H = g.height;
    const double nn[3] = {s.normal[0], s.normal[1], s.normal[2]};
    const double band_k = band[k], sigma_k = sigma[k];
    const cv::Mat& mask = masks[k];
    const cv::Mat& filled = fills[k];
    std::normal_distribution<double> noise(0, sigma_k);
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        if (!mask.at<std::uint8_t>(r, c)) continue;
        // Only occluded cells are missing surface; a clutter cell (occupied off the plane) is too.
        const double d = std::clamp((filled.at<std::uint16_t>(r, c) - 32768.0) / 10000.0, -band_k, band_k) + noise(rng);
        const double uu = (c + 0.5) * g.cell, vv = (H - r - 0.5) * g.cell;
        Vec3d p;
        for (int i = 0; i < 3; ++i) p[i] = g.origin[i] + uu * g.u[i] + vv * g.v[i] + d * nn[i];
        add(p, kind_label(s.kind), static_cast<float>(k), 1.f);
        ++sum.filled;
      }
    masks[k].release(), fills[k].release();
  }
  sum.seconds = now_seconds() - t0;
}

}  // namespace roomtrace
