#include "pipeline/room/storey.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <numeric>
#include <sstream>
#include <unordered_set>

#include "pipeline/core/parallel.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/room/plan_complex.hpp"
#include "pipeline/room/storey_steps.hpp"

namespace roomtrace {
using Eigen::Vector2d;
using Eigen::Vector3d;
using storey_steps::Candidate;
using storey_steps::PlanMaps;
using storey_steps::Evidence;
using storey_steps::Proto;

namespace {

Vector3d pt(const PointCloud& c, std::uint32_t i) {
  const float* p = c.local(i);
  const auto& o = c.offset();
  return {o[0] + p[0], o[1] + p[1], o[2] + p[2]};
}

bool in_poly(const std::vector<P2>& poly, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
    if ((poly[i][1] > y) != (poly[j][1] > y) && x < (poly[j][0] - poly[i][0]) * (y - poly[i][1]) / (poly[j][1] - poly[i][1]) + poly[i][0])
      in = !in;
  return in;
}

double poly_area(const std::vector<P2>& p) {
  double a2 = 0;
  for (std::size_t i = 0, j = p.size() - 1; i < p.size(); j = i++) a2 += p[j][0] * p[i][1] - p[i][0] * p[j][1];
  return a2 / 2;
}

struct Fit {
  Vector3d n, c;
  double d = 0, rms = 0;
};
Fit fit_points(const PointCloud& cloud, const std::vector<std::uint32_t>& idx) {
  Vector3d mean = Vector3d::Zero();
  for (auto i : idx) mean += pt(cloud, i);
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (auto i : idx) {
    const Vector3d d = pt(cloud, i) - mean;
    C += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Fit f;
  f.n = es.eigenvectors().col(0);
  f.rms = std::sqrt(std::max(0.0, es.eigenvalues()(0)) / static_cast<double>(idx.size()));
  f.c = mean;
  f.d = -f.n.dot(f.c);
  return f;
}

std::string plane_list(const PlanesResult& pr) {
  std::ostringstream s;
  s.precision(2);
  s << std::fixed;
  for (std::size_t k = 0; k < pr.planes.size() && k < 12; ++k) {
    const auto& p = pr.planes[k];
    s << (k ? "; " : "") << "P" << k + 1 << " n=(" << p.normal[0] << "," << p.normal[1] << "," << p.normal[2] << ") at (" << p.centroid[0] << ","
      << p.centroid[1] << "," << p.centroid[2] << ") " << p.inliers.size() << " pts";
  }
  if (pr.planes.size() > 12) s << "; ... " << pr.planes.size() - 12 << " more";
  if (pr.planes.empty()) s << "none";
  return s.str();
}

// ---- levels: floor and ceiling layers -------------------------------------------------
struct Layer {
  double z = 0, area = 0;
  std::vector<int> planes;
  std::size_t points = 0;
};

struct Levels {
  double floor_z = 0;
  std::vector<int> floor_layers, ceiling_layers;  // into layers
  std::vector<int> mid_layers;                    // furniture tops between them (tables, cabinets, sills)
  std::vector<Layer> layers;
};

// Horizontal pieces within layer_merge in height are one layer. The floor is the large layer
// with the most points under the layers 1.8-6 m above it (a ceiling covers the floor, not the
// ground seen through a window); with scanners it lies under them.
Levels find_levels(const PointCloud& cloud, const std::vector<Plane>& planes, const std::vector<int>& horiz, const std::vector<Vec3d>& origins,
                   const RoomOptions& opt) {
  Levels L;
  std::vector<int> h = horiz;
  std::sort(h.begin(), h.end(), [&](int a, int b) { return planes[a].centroid[2] < planes[b].centroid[2]; });
  for (int k : h) {
    const Plane& p = planes[k];
    if (L.layers.empty() || p.centroid[2] - L.layers.back().z > opt.layer_merge) L.layers.push_back(Layer{p.centroid[2], 0, {}, 0});
    Layer& y = L.layers.back();
    y.z = (y.z * y.area + p.centroid[2] * p.area) / (y.area + p.area + 1e-12);
    y.area += p.area;
    y.planes.push_back(k);
    y.points += p.inliers.size();
  }
  const double coarse = 0.25;
  auto cell_key = [&](const Vector3d& q) {
    return (static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(q.x() / coarse)) + (1 << 30)) << 32) |
           static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(q.y() / coarse)) + (1 << 30));
  };
  std::vector<std::unordered_set<std::uint64_t>> cells(L.layers.size());
  for (std::size_t i = 0; i < L.layers.size(); ++i)
    for (int k : L.layers[i].planes)
      for (auto idx : planes[k].inliers) cells[i].insert(cell_key(pt(cloud, idx)));
  double lowest_origin = 1e300;
  for (auto& o : origins) lowest_origin = std::min(lowest_origin, o[2]);
  int best = -1;
  double best_score = -1;
  for (std::size_t i = 0; i < L.layers.size(); ++i) {
    const Layer& f = L.layers[i];
    if (f.area < opt.min_floor_area || f.z > lowest_origin - 0.2) continue;
    std::unordered_set<std::uint64_t> above;
    for (std::size_t j = 0; j < L.layers.size(); ++j)
      if (L.layers[j].z > f.z + 1.8 && L.layers[j].z < f.z + 6) above.insert(cells[j].begin(), cells[j].end());
    double score = 0;
    for (auto c : cells[i]) score += above.count(c);
    score = score * 1e6 + f.area;  // covered cells first, area breaks ties (no ceiling seen at all)
    if (score > best_score) best_score = score, best = static_cast<int>(i);
  }
  if (best < 0) return L;
  L.floor_z = L.layers[static_cast<std::size_t>(best)].z;
  for (std::size_t i = 0; i < L.layers.size(); ++i) {
    const double dz = L.layers[i].z - L.floor_z;
    if (std::fabs(dz) <= 0.1) L.floor_layers.push_back(static_cast<int>(i));
    else if (dz > 1.8 && dz < 6 && L.layers[i].area >= 0.3) L.ceiling_layers.push_back(static_cast<int>(i));
    else if (dz > 0.3 && dz <= 1.8) L.mid_layers.push_back(static_cast<int>(i));
  }
  // A ceiling seen at all is seen over a good part of the storey: cabinet and door tops at
  // 2 m in a scan without its ceiling are a few m², not a quarter of the floor.
  double fa = 0, ca = 0;
  for (int i : L.floor_layers) fa += L.layers[i].area;
  for (int i : L.ceiling_layers) ca += L.layers[i].area;
  if (ca < 0.25 * fa) {
    for (int i : L.ceiling_layers) L.mid_layers.push_back(i);
    L.ceiling_layers.clear();
  }
  return L;
}

// The ceiling height on one side of a wall (side ±1 along n), 15-50 cm from it: the highest
// ceiling point there (a shelf's top board is no ceiling); NaN where none was seen.
double local_ceiling(const PlanMaps& m, const Vector2d& q, const Vector2d& n, double side) {
  double best = std::numeric_limits<double>::quiet_NaN();
  for (double off : {0.15, 0.3, 0.5}) {
    const Vector2d p = q + side * off * n;
    const long k = m.grid.index(p.x(), p.y());
    if (k >= 0 && !std::isnan(m.ceil_z[static_cast<std::size_t>(k)]) && !(m.ceil_z[static_cast<std::size_t>(k)] <= best))
      best = m.ceil_z[static_cast<std::size_t>(k)];
  }
  return best;
}

}  // namespace

// ---- candidates: vertical planes with their coverage profile ----------------------------
namespace storey_steps {
// Per bin of a candidate's length: what its points show against the ceiling on either side.
enum Bin : std::uint8_t { none = 0, partial = 1, wall = 2, lintel = 3 };

std::vector<Candidate> find_candidates(const PointCloud& cloud, const std::vector<Plane>& planes, const std::vector<int>& vert, const PlanMaps& maps,
                                       double floor_z, const RoomOptions& opt, std::map<std::string, int>& discarded) {
  // Coplanar pieces (one wall seen on both sides of a door, or split by clutter) are one candidate.
  std::vector<int> order = vert;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return planes[a].inliers.size() > planes[b].inliers.size(); });
  const double ma = std::cos(opt.merge_angle_deg * M_PI / 180);
  std::vector<Candidate> cands;
  std::vector<std::array<double, 2>> extent;  // per candidate, along its t
  // A plane's extent along t over its solid stretch: the points of a perpendicular wall or of
  // a ceiling within the inlier distance make thin strips where they cross the line (across a
  // corridor, say), which would make two rooms' walls nearly in line look like they meet.
  auto span = [&](const Plane& p, const Vector2d& t) {
    constexpr double kBin = 0.2;
    std::vector<double> sv;
    sv.reserve(p.inliers.size());
    for (auto i : p.inliers) {
      const Vector3d q = pt(cloud, i);
      sv.push_back(t.dot(Vector2d(q.x(), q.y())));
    }
    const auto [lo, hi] = std::minmax_element(sv.begin(), sv.end());
    const double s0 = *lo;
    std::vector<int> cnt(static_cast<std::size_t>((*hi - s0) / kBin) + 1, 0);
    for (double v : sv) ++cnt[static_cast<std::size_t>((v - s0) / kBin)];
    std::vector<int> filled;
    for (int c : cnt)
      if (c) filled.push_back(c);
    std::nth_element(filled.begin(), filled.begin() + filled.size() / 2, filled.end());
    const double solid = 0.35 * filled[filled.size() / 2];
    // Solid runs of two bins or more (a crossing strip is one bin wide); all solid bins when
    // no run is that long.
    std::size_t f = cnt.size(), l = 0, f1 = cnt.size(), l1 = 0;
    for (std::size_t a = 0; a < cnt.size();) {
      if (cnt[a] < solid) {
        ++a;
        continue;
      }
      std::size_t b = a;
      while (b + 1 < cnt.size() && cnt[b + 1] >= solid) ++b;
      f1 = std::min(f1, a), l1 = std::max(l1, b);
      if (b > a) f = std::min(f, a), l = std::max(l, b);
      a = b + 1;
    }
    if (f > l) f = f1, l = l1;
    std::array<double, 2> e{1e300, -1e300};
    for (double v : sv) {
      const auto bin = static_cast<std::size_t>((v - s0) / kBin);
      if (bin >= f && bin <= l) e[0] = std::min(e[0], v), e[1] = std::max(e[1], v);
    }
    return e;
  };
  for (int k : order) {
    const Plane& p = planes[k];
    Vector2d n(p.normal[0], p.normal[1]);
    const double len = n.norm();
    double d = p.d / len;
    n /= len;
    bool merged = false;
    for (std::size_t ci = 0; ci < cands.size(); ++ci) {
      Candidate& c = cands[ci];
      const double dot = c.n.dot(n);
      if (std::fabs(dot) < ma) continue;
      const Vector2d cen(p.centroid[0], p.centroid[1]);
      const double off = std::fabs(c.n.dot(cen) + c.d);
      if (off > opt.merge_offset) continue;
      // Pieces a few cm apart are one wall only where they meet along it (a door leaf in its
      // gap); far apart along the line they are two rooms' walls nearly in line.
      const auto e = span(p, c.t);
      const double gap = std::max(e[0] - extent[ci][1], extent[ci][0] - e[1]);
      if (off > 0.015 && gap > 0.5) continue;
      extent[ci] = {std::min(extent[ci][0], e[0]), std::max(extent[ci][1], e[1])};
      c.planes.push_back(k);
      merged = true;
      break;
    }
    if (!merged) {
      Candidate c;
      c.n = n, c.d = d, c.t = Vector2d(-n.y(), n.x());
      c.planes.push_back(k);
      extent.push_back(span(p, c.t));
      cands.push_back(std::move(c));
    }
  }
  std::vector<Candidate> out;
  for (auto& c : cands) {
    // Refit: on the union when the pieces agree within 1 cm, else the largest piece (a closed
    // door leaf 4 cm behind the wall must not pull it).
    const Plane& big = planes[c.planes[0]];
    bool agree = true;
    for (int k : c.planes) {
      const Plane& b = planes[k];
      const double e = big.normal[0] * b.centroid[0] + big.normal[1] * b.centroid[1] + big.normal[2] * b.centroid[2] + big.d;
      if (std::fabs(e) > 0.01) agree = false;
    }
    for (int k : c.planes)
      if (agree || k == c.planes[0]) c.inliers.insert(c.inliers.end(), planes[k].inliers.begin(), planes[k].inliers.end());
    std::sort(c.inliers.begin(), c.inliers.end());
    Fit f = fit_points(cloud, c.inliers);
    f.n.z() = 0;  // walls are vertical in the plan
    f.n.normalize();
    f.d = -f.n.dot(f.c);
    c.n3 = f.n, c.d3 = f.d, c.rms = f.rms;
    c.n = Vector2d(f.n.x(), f.n.y()), c.d = f.d, c.t = Vector2d(-c.n.y(), c.n.x());
    // Profile: per 10 cm of length, the lowest and highest point of all pieces (any piece
    // counts for coverage, agreeing or not).
    double s0 = 1e300, s1 = -1e300;
    std::vector<std::pair<double, double>> sz;
    for (int k : c.planes)
      for (auto i : planes[k].inliers) {
        const Vector3d q = pt(cloud, i);
        const double s = c.t.dot(Vector2d(q.x(), q.y()));
        sz.push_back({s, q.z()});
        s0 = std::min(s0, s), s1 = std::max(s1, s);
      }
    // Bins of 10 cm, longer on a sparse wall (about a dozen points a bin, at most 40 cm) so
    // that each bin's lowest and highest point mean something.
    const double kBin = std::clamp(12.0 * (s1 - s0) / std::max<std::size_t>(1, sz.size()), 0.1, 0.4);
    const int nb = std::max(1, static_cast<int>(std::ceil((s1 - s0) / kBin)));
    std::vector<float> zlo(nb, 1e30f), zhi(nb, -1e30f);
    std::vector<int> cnt(nb, 0);
    for (auto& [s, z] : sz) {
      const int b = std::min(nb - 1, static_cast<int>((s - s0) / kBin));
      zlo[b] = std::min(zlo[b], static_cast<float>(z)), zhi[b] = std::max(zhi[b], static_cast<float>(z)), ++cnt[b];
    }
    c.s0 = s0, c.bin = kBin;
    c.bins.assign(nb, none);
    int wall_bins = 0;
    for (int b = 0; b < nb; ++b) {
      if (cnt[b] < 2) continue;
      const Vector2d q = -c.d * c.n + (s0 + (b + 0.5) * kBin) * c.t;
      // Against the ceiling of either side (a low room's wall next to a tall one reaches its own).
      std::uint8_t state = partial;
      const double c1 = local_ceiling(maps, q, c.n, 1), c2 = local_ceiling(maps, q, c.n, -1);
      if (std::isnan(c1) && std::isnan(c2)) {
        // No ceiling seen by this wall (an RGB-D sweep that missed it): a wall stands from
        // near the floor to near the walls' top (a 2 m shelf under 2.55 m walls is no wall).
        const double H = maps.ceil_default - floor_z;
        if (zhi[b] >= maps.ceil_default - std::max(opt.wall_top_tolerance, 0.15 * H) &&
            (zlo[b] <= floor_z + 0.5 || zhi[b] - zlo[b] >= std::max(opt.min_wall_span, 0.3 * H)))
          state = wall;
      }
      for (double top : {c1, c2}) {
        if (std::isnan(top)) continue;
        const double H = top - floor_z;
        if (zhi[b] < top - opt.wall_top_tolerance) continue;
        // A wall is seen from near the floor to near the ceiling, or over clutter up to the
        // ceiling over a good part of the height; a strip only under the ceiling is a beam,
        // a duct or a door's lintel; a face that stops short of the ceiling is furniture.
        if (zlo[b] <= floor_z + 0.5 || zhi[b] - zlo[b] >= std::max(opt.min_wall_span, 0.3 * H)) state = wall;
        else if (zlo[b] >= floor_z + std::min(1.7, 0.6 * H) && state != wall) state = lintel;
      }
      c.bins[b] = state;
      wall_bins += state == wall;
    }
    c.wall_len = wall_bins * kBin;
    if (c.wall_len < opt.min_support) {
      int lint = 0, part = 0;
      for (auto b : c.bins) lint += b == lintel, part += b == partial;
      ++discarded[lint > part ? "vertical, only under the ceiling (beam, duct, bulkhead)" : "vertical, not reaching the ceiling (furniture, shelf)"];
      continue;
    }
    // Floor seen on the line, or on both sides of it within 3 cells, over most of a gap:
    // open floor (the two walls of a corridor's two sides in line), not a wall hidden behind
    // a shelf or cabinet, which hides the floor in front of the wall (its own side) deeply.
    // Both sides, because the cell behind a face holds the next room's floor (storey seed
    // 5320: cabinets made door gaps between offices); within 30 cm because a shadow may
    // run along the line (seed 5310: a 20-30 cm band across the corridor cut it there).
    auto floor_seen_on = [&](const Candidate& cc, int g0, int g1, double bin) {
      int seen = 0, all = 0;
      auto floor_at = [&](const Vector2d& q) {
        const long k = maps.grid.index(q.x(), q.y());
        return k >= 0 && maps.raw_floor[static_cast<std::size_t>(k)];
      };
      const double c1 = maps.grid.cell;
      for (double sg = cc.s0 + g0 * bin; sg < cc.s0 + g1 * bin; sg += 0.5 * c1) {
        const Vector2d q = -cc.d * cc.n + sg * cc.t;
        ++all;
        auto side = [&](double sgn) {
          for (int k = 1; k <= 3; ++k)
            if (floor_at(q + sgn * k * c1 * cc.n)) return true;
          return false;
        };
        seen += floor_at(q) || (side(1) && side(-1));
      }
      return all > 0 && seen * 5 >= all * 2;
    };
    // Runs of wall bins (sampling holes of up to 2 bins closed), then the gaps between them.
    std::vector<std::array<int, 2>> runs;
    for (int b = 0; b < nb;) {
      if (c.bins[b] != wall) { ++b; continue; }
      int e = b;
      while (e + 1 < nb) {
        int g = e + 1;
        while (g < nb && (g - e - 1) * kBin <= 0.25 && c.bins[g] != wall) ++g;
        if (g < nb && (g - e - 1) * kBin <= 0.25 && c.bins[g] == wall) e = g;
        else break;
      }
      runs.push_back({b, e + 1});
      b = e + 1;
    }
    for (std::size_t r = 0; r < runs.size(); ++r) {
      const double a = s0 + runs[r][0] * kBin, b = s0 + runs[r][1] * kBin;
      c.barrier.push_back({a, b});
      if (r + 1 == runs.size()) break;
      const int g0 = runs[r][1], g1 = runs[r + 1][0];
      const double gap = (g1 - g0) * kBin;
      int lint = 0;
      for (int q = g0; q < g1; ++q) lint += c.bins[q] == lintel;
      const double len_a = (runs[r][1] - runs[r][0]) * kBin, len_b = (runs[r + 1][1] - runs[r + 1][0]) * kBin;
      // A door gap: a lintel over a floor-reaching hole through which the floor is seen (a
      // cabinet against the wall leaves a lintel-like strip too, but hides the floor).
      if (gap >= opt.door_min_width && gap <= opt.door_max_width && lint * 3 >= 2 * (g1 - g0) && floor_seen_on(c, g0, g1, kBin)) {
        c.doors.push_back({s0 + g0 * kBin, s0 + g1 * kBin});
        c.barrier.push_back({s0 + g0 * kBin, s0 + g1 * kBin});
      } else if (gap <= opt.max_gap && gap <= len_a + len_b && !floor_seen_on(c, g0, g1, kBin)) {
        c.barrier.push_back({s0 + g0 * kBin, s0 + g1 * kBin});  // unseen wall (a shelf in front): bridged
      } else if (gap >= opt.door_min_width && gap <= opt.door_max_width && std::min(len_a, len_b) >= 0.2) {
        // Door-wide and walled on both sides, but no lintel seen (a door to the ceiling, a
        // lintel hidden or in another plane): a passage that may split two rooms (join_rooms).
        c.necks.push_back({s0 + g0 * kBin, s0 + g1 * kBin});
      }
    }
    std::sort(c.barrier.begin(), c.barrier.end());
    c.lo = c.barrier.front()[0], c.hi = c.barrier.back()[1];
    out.push_back(std::move(c));
  }
  return out;
}
}  // namespace storey_steps

namespace {

// Length of [a, b] covered by the sorted (possibly overlapping) intervals.
double covered(const std::vector<std::array<double, 2>>& iv, double a, double b) {
  if (a > b) std::swap(a, b);
  double sum = 0, reach = a;
  for (auto& v : iv) {
    const double lo = std::max(v[0], reach), hi = std::min(v[1], b);
    if (hi > lo) sum += hi - lo, reach = hi;
  }
  return sum;
}

// Shortens segment a-b to the grid's box (Liang-Barsky); leaves it when it misses the box.
void clip_to_box(Vector2d& a, Vector2d& b, const plan::Grid& g) {
  const double x0 = g.x0, y0 = g.y0, x1 = g.x0 + g.nx * g.cell, y1 = g.y0 + g.ny * g.cell;
  const Vector2d d = b - a;
  double t0 = 0, t1 = 1;
  const double p[4] = {-d.x(), d.x(), -d.y(), d.y()}, q[4] = {a.x() - x0, x1 - a.x(), a.y() - y0, y1 - a.y()};
  for (int i = 0; i < 4; ++i) {
    if (std::fabs(p[i]) < 1e-12) {
      if (q[i] < 0) return;
      continue;
    }
    const double r = q[i] / p[i];
    if (p[i] < 0) t0 = std::max(t0, r);
    else t1 = std::min(t1, r);
  }
  if (t0 >= t1) return;
  const Vector2d a0 = a;
  a = a0 + t0 * d, b = a0 + t1 * d;
}

}  // namespace

namespace storey_steps {
bool seen_only_from_outside(const Proto& p, const std::vector<Vec3d>& origins, double open_max, double reach) {
  if (origins.empty() || p.open_length <= open_max || p.poly.size() < 3) return false;
  for (const Vec3d& o : origins) {
    if (in_poly(p.poly, o[0], o[1])) return false;
    for (std::size_t k = 0; k < p.poly.size(); ++k) {
      const P2 &a = p.poly[k], &b = p.poly[(k + 1) % p.poly.size()];
      const Vector2d A(a[0], a[1]), B(b[0], b[1]), q(o[0], o[1]);
      const double t = std::clamp((q - A).dot(B - A) / std::max((B - A).squaredNorm(), 1e-12), 0.0, 1.0);
      if ((A + t * (B - A) - q).norm() <= reach) return false;
    }
  }
  return true;
}
}  // namespace storey_steps

namespace storey_steps {
// Removes walls shorter than min_len from an outline: a short step between two parallel walls
// (two rooms' lines a few cm apart, a sliver at a corner) goes with the shorter wall beside
// it, a short cut across a corner goes; the neighbours meet where their lines cross.
void simplify_outline(std::vector<P2>& poly, std::vector<int>& cand, double min_len) {
  auto len = [&](std::size_t i) {
    const P2 &a = poly[i], &b = poly[(i + 1) % poly.size()];
    return std::hypot(b[0] - a[0], b[1] - a[1]);
  };
  auto dir = [&](std::size_t i) {
    const P2 &a = poly[i], &b = poly[(i + 1) % poly.size()];
    return Vector2d(b[0] - a[0], b[1] - a[1]).normalized();
  };
  // Lines of edges h and j meet at X; false when they are parallel.
  auto meet = [&](std::size_t h, std::size_t j, P2& X) {
    const Vector2d a(poly[h][0], poly[h][1]), u = dir(h), b(poly[j][0], poly[j][1]), v = dir(j);
    const double den = u.x() * v.y() - u.y() * v.x();
    if (std::fabs(den) < std::sin(10 * M_PI / 180)) return false;
    const double t = ((b.x() - a.x()) * v.y() - (b.y() - a.y()) * v.x()) / den;
    X = {a.x() + t * u.x(), a.y() + t * u.y()};
    return true;
  };
  // A spike (two edges meeting at under 20 degrees, less than 30 cm apart at their other
  // ends) is a sliver of the complex between two lines nearly in line, not a room's corner
  // (sample3: spikes of 0.2-0.9 m into the wall beside): its tip goes.
  for (bool cut = true; cut && poly.size() > 3;) {
    cut = false;
    for (std::size_t i = 0; i < poly.size() && poly.size() > 3; ++i) {
      const std::size_t n = poly.size(), h = (i + n - 1) % n, j = (i + 1) % n;
      const Vector2d p(poly[i][0], poly[i][1]), a(poly[h][0], poly[h][1]), b(poly[j][0], poly[j][1]);
      const Vector2d u = a - p, v = b - p;
      if (u.norm() < 1e-9 || v.norm() < 1e-9 || (a - b).norm() >= 0.3) continue;
      if (u.normalized().dot(v.normalized()) < std::cos(20 * M_PI / 180)) continue;
      poly.erase(poly.begin() + static_cast<std::ptrdiff_t>(i));
      cand.erase(cand.begin() + static_cast<std::ptrdiff_t>(i));  // the base keeps edge h's candidate
      cut = true;
    }
  }
  for (int guard = 0; guard < 1000 && poly.size() > 3; ++guard) {
    std::size_t i = 0;
    for (std::size_t k = 1; k < poly.size(); ++k)
      if (len(k) < len(i)) i = k;
    if (len(i) >= min_len) break;
    const std::size_t n = poly.size(), h = (i + n - 1) % n, j = (i + 1) % n;
    P2 X;
    std::vector<std::size_t> drop;  // edges to remove (their start vertices)
    std::size_t a = h, b = j;       // the edges that then meet
    bool in_line = false;  // a and b then lie on one line: a runs on to b's end
    if (meet(h, j, X)) {
      drop = {i};
    } else {
      // A step: the shorter neighbour goes too, its other neighbour meets the longer one.
      if (len(h) <= len(j)) drop = {h, i}, a = (h + n - 1) % n, b = j;
      else drop = {i, j}, a = h, b = (j + 1) % n;
      if (poly.size() - drop.size() < 3) break;
      if (!meet(a, b, X)) {
        // Parallel: one wall when they are in line within 5 cm (two candidates of one face
        // mm apart, storey seed 5320: a 12 cm and a 0 cm wall in the corridor's side),
        // else a real step that stays.
        const Vector2d pa(poly[a][0], poly[a][1]), u = dir(a), pb(poly[b][0], poly[b][1]);
        const double off = std::fabs(u.x() * (pb.y() - pa.y()) - u.y() * (pb.x() - pa.x()));
        if (off > 0.05 || poly.size() - drop.size() < 4) break;
        if (len(b) > len(a)) cand[a] = cand[b];
        drop.push_back(b);
        in_line = true;
      }
    }
    // Vertex b (start of edge b) becomes X; the dropped edges' start vertices go.
    if (!in_line) poly[b] = X;
    std::sort(drop.begin(), drop.end());
    for (auto it = drop.rbegin(); it != drop.rend(); ++it) {
      poly.erase(poly.begin() + static_cast<std::ptrdiff_t>(*it));
      cand.erase(cand.begin() + static_cast<std::ptrdiff_t>(*it));
    }
  }
}
}  // namespace storey_steps

namespace {

// ---- free space: scanner rays in plan ------------------------------------------------
// Each point's ray starts at its own scanner (attribute scan_id; a single known scanner when
// the cloud has none); points of a scan without origin cast none.
void trace_free_space(const PointCloud& cloud, const std::vector<std::optional<Vec3d>>& scan_origins, PlanMaps& m) {
  const auto& g = m.grid;
  // Only rays ending inside (over floor or under ceiling): a ray through a window to the
  // facade across the street proves nothing about the plan.
  std::vector<std::uint8_t> inside(g.size(), 0);
  for (std::size_t k = 0; k < g.size(); ++k) inside[k] = m.floor_hits[k] || m.ceil_hits[k];
  std::vector<std::uint8_t> near(g.size(), 0);
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i) {
      if (!inside[static_cast<std::size_t>(j) * g.nx + i]) continue;
      for (int dj = -2; dj <= 2; ++dj)
        for (int di = -2; di <= 2; ++di) {
          const int a = i + di, b = j + dj;
          if (a >= 0 && b >= 0 && a < g.nx && b < g.ny) near[static_cast<std::size_t>(b) * g.nx + a] = 1;
        }
    }
  const Attribute* sid = cloud.find("scan_id");
  if (!sid && !(scan_origins.size() == 1 && scan_origins[0])) return;
  const std::size_t stride = std::max<std::size_t>(1, cloud.size() / 400000);
  // The rays on every core, each part counting into its own map; the parts' saturated sums
  // saturated again are the serial counts (min(a + b, cap) = min(total, cap)).
  const std::size_t rays = (cloud.size() + stride - 1) / stride;
  const int parts = std::max(1, std::min(thread_count(0), static_cast<int>(rays / 20000)));
  std::vector<std::vector<std::uint16_t>> part_hits(static_cast<std::size_t>(parts - 1), std::vector<std::uint16_t>(g.size(), 0));
  parallel_for(static_cast<std::size_t>(parts), parts, [&](std::size_t part) {
    std::vector<std::uint16_t>& hits = part == 0 ? m.free_hits : part_hits[part - 1];
    const std::size_t r0 = rays * part / parts, r1 = rays * (part + 1) / parts;
    for (std::size_t i = r0 * stride; i < r1 * stride && i < cloud.size(); i += stride) {
      const std::size_t sk = sid ? static_cast<std::size_t>(sid->data[i]) : 0;
      if (sk >= scan_origins.size() || !scan_origins[sk]) continue;
      const Vec3d& o = *scan_origins[sk];
      const Vector3d q = pt(cloud, static_cast<std::uint32_t>(i));
      const long end = g.index(q.x(), q.y());
      if (end < 0 || !near[static_cast<std::size_t>(end)]) continue;
      const double dx = q.x() - o[0], dy = q.y() - o[1], L = std::hypot(dx, dy);
      const double stop = L - 2 * g.cell;
      long last = -1;
      for (double s = 0; s < stop; s += 0.5 * g.cell) {
        const long k = g.index(o[0] + dx * s / L, o[1] + dy * s / L);
        if (k < 0) break;
        if (k != last && hits[static_cast<std::size_t>(k)] < 65535) ++hits[static_cast<std::size_t>(k)];
        last = k;
      }
    }
  });
  for (auto& ph : part_hits)
    for (std::size_t k = 0; k < g.size(); ++k) m.free_hits[k] = static_cast<std::uint16_t>(std::min(65535, m.free_hits[k] + ph[k]));
}

[[noreturn]] void fail_storey(const PlanesResult& pr, const std::string& what) {
  throw RoomError("room: " + what + " (planes seen: " + plane_list(pr) + ")");
}

// ---- plan maps: the grid over the floor and ceiling points, ceiling heights ----------------
// Outliers seen through windows stay out of the grid.
PlanMaps make_plan_maps(const PointCloud& cloud, const PlanesResult& pr, const Levels& lv, const std::vector<int>& vert,
                        const std::vector<Vec3d>& origins, const RoomOptions& opt, StoreySummary& sum) {
  const auto& planes = pr.planes;
  auto fail = [&](const std::string& what) { fail_storey(pr, what); };
  PlanMaps maps;
  {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    auto grow = [&](const Vector3d& q) { x0 = std::min(x0, q.x()), y0 = std::min(y0, q.y()), x1 = std::max(x1, q.x()), y1 = std::max(y1, q.y()); };
    for (int li : lv.floor_layers)
      for (int k : lv.layers[li].planes)
        for (auto i : planes[k].inliers) grow(pt(cloud, i));
    for (int li : lv.ceiling_layers)
      for (int k : lv.layers[li].planes)
        for (auto i : planes[k].inliers) grow(pt(cloud, i));
    const double pad = opt.extend + 1.0;
    // A camera seeing one side of a room sees little floor: its walls and the camera itself
    // lie outside the floor's box. The box grows over the scanners and over wall points up to
    // 2.5 m beyond it, only where they would fall outside the pad (a closed scan's grid stays
    // as it was); walls seen through windows farther out stay out.
    {
      const double bx0 = x0, by0 = y0, bx1 = x1, by1 = y1, reach = 2.5, keep = pad - 0.5;
      auto grow_out = [&](const Vector3d& q) {
        if (q.x() < bx0 - reach || q.x() > bx1 + reach || q.y() < by0 - reach || q.y() > by1 + reach) return;
        if (q.x() < bx0 - keep || q.x() > bx1 + keep || q.y() < by0 - keep || q.y() > by1 + keep) grow(q);
      };
      if (x0 <= x1) {
        for (int k : vert)
          for (auto i : planes[k].inliers) grow_out(pt(cloud, i));
        for (auto& o : origins)
          if (o[0] < bx0 - keep || o[0] > bx1 + keep || o[1] < by0 - keep || o[1] > by1 + keep) grow(Vector3d(o[0], o[1], o[2]));
      }
    }
    double cell = opt.plan_cell;
    while ((x1 - x0 + 2 * pad) * (y1 - y0 + 2 * pad) / (cell * cell) > 4e6) cell *= 1.5;  // a memory guard for huge extents
    maps.grid = {x0 - pad, y0 - pad, cell, static_cast<int>(std::ceil((x1 - x0 + 2 * pad) / cell)), static_cast<int>(std::ceil((y1 - y0 + 2 * pad) / cell))};
  }
  const std::size_t ncell = maps.grid.size();
  maps.floor_hits.assign(ncell, 0), maps.ceil_hits.assign(ncell, 0), maps.free_hits.assign(ncell, 0), maps.top_hits.assign(ncell, 0);
  maps.ceil_z.assign(ncell, std::numeric_limits<float>::quiet_NaN());
  std::vector<double> czs;
  for (int li : lv.ceiling_layers)
    for (int k : lv.layers[li].planes)
      for (auto i : planes[k].inliers) {
        const Vector3d q = pt(cloud, i);
        const long c = maps.grid.index(q.x(), q.y());
        if (c < 0) continue;
        if (!(maps.ceil_z[c] >= q.z())) maps.ceil_z[c] = static_cast<float>(q.z());
        czs.push_back(q.z());
      }
  maps.raw_floor.assign(ncell, 0);
  for (int li : lv.floor_layers)
    for (int k : lv.layers[li].planes)
      for (auto i : planes[k].inliers) {
        const Vector3d q = pt(cloud, i);
        const long c = maps.grid.index(q.x(), q.y());
        if (c >= 0) maps.raw_floor[static_cast<std::size_t>(c)] = 1;
      }
  if (!czs.empty()) {
    std::nth_element(czs.begin(), czs.begin() + czs.size() / 2, czs.end());
    maps.ceil_default = czs[czs.size() / 2];
  } else {  // no ceiling: walls end where their points end
    if (!opt.allow_missing_ceiling) fail("no ceiling found: no large horizontal plane 1.8-6 m over the floor at z = " + std::to_string(lv.floor_z));
    std::vector<double> zs;
    for (int k : vert)
      for (auto i : planes[k].inliers) zs.push_back(pt(cloud, i).z());
    std::nth_element(zs.begin(), zs.begin() + zs.size() * 98 / 100, zs.end());
    maps.ceil_default = zs[zs.size() * 98 / 100];
    sum.warnings.push_back("no ceiling found (no large horizontal plane 1.8-6 m over the floor): ceiling inferred from the wall tops at z = " +
                           std::to_string(maps.ceil_default));
  }
  if (maps.ceil_default - lv.floor_z < 1.0) fail("floor and ceiling only " + std::to_string(maps.ceil_default - lv.floor_z) + " m apart");
  return maps;
}

// ---- coverage: floor, ceiling and furniture tops per cell, free space from the scanners ----
void add_coverage(const PointCloud& cloud, const std::vector<Plane>& planes, const Levels& lv, const std::vector<Candidate>& cands,
                  const std::vector<std::optional<Vec3d>>& scan_origins, const RoomOptions& opt, PlanMaps& maps) {
  // Floor and ceiling coverage, without the strip along each wall: a floor plane's inliers
  // include the foot of every wall (within its distance tolerance), which would cover the
  // inside of a wall.
  // Each candidate listed in the 8 x 8-cell blocks its strip's box (a cell of slack) touches:
  // a point is tested against those only, the same test (a storey has a hundred candidates).
  const plan::Grid& g = maps.grid;
  const int B = 8, bnx = (g.nx + B - 1) / B, bny = (g.ny + B - 1) / B;
  std::vector<std::vector<int>> block_cands(static_cast<std::size_t>(bnx) * bny);
  for (int k = 0; k < static_cast<int>(cands.size()); ++k) {
    const Candidate& c = cands[k];
    const double m = opt.wall_margin + g.cell;
    const Vector2d a = -c.d * c.n + (c.lo - opt.wall_margin) * c.t, b = -c.d * c.n + (c.hi + opt.wall_margin) * c.t;
    auto blk = [&](double v, double v0, int n) { return std::clamp(static_cast<int>(std::floor((v - v0) / (B * g.cell))), 0, n - 1); };
    const int i0 = blk(std::min(a.x(), b.x()) - m, g.x0, bnx), i1 = blk(std::max(a.x(), b.x()) + m, g.x0, bnx);
    const int j0 = blk(std::min(a.y(), b.y()) - m, g.y0, bny), j1 = blk(std::max(a.y(), b.y()) + m, g.y0, bny);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) block_cands[static_cast<std::size_t>(j) * bnx + i].push_back(k);
  }
  auto near_wall = [&](const Vector3d& q, long cell) {
    const std::size_t bk = static_cast<std::size_t>(cell / g.nx / B) * bnx + static_cast<std::size_t>(cell % g.nx / B);
    for (int k : block_cands[bk])
      if (const Candidate& c = cands[k]; std::fabs(c.n.x() * q.x() + c.n.y() * q.y() + c.d) < opt.wall_margin) {
        const double s = c.t.dot(Vector2d(q.x(), q.y()));
        if (s >= c.lo - opt.wall_margin && s <= c.hi + opt.wall_margin) return true;
      }
    return false;
  };
  auto add_hits = [&](const std::vector<int>& layer_ids, std::vector<std::uint16_t>& hits) {
    for (int li : layer_ids)
      for (int k : lv.layers[li].planes)
        for (auto i : planes[k].inliers) {
          const Vector3d q = pt(cloud, i);
          const long c = maps.grid.index(q.x(), q.y());
          if (c >= 0 && hits[c] < 65535 && !near_wall(q, c)) ++hits[c];
        }
  };
  // The three maps are independent (each its own counts, the rest read only): on every core
  // (a hall's floor and ceiling hold about as many inliers).
  parallel_for(3, 0, [&](std::size_t m) {
    if (m == 0) add_hits(lv.floor_layers, maps.floor_hits);
    else if (m == 1) add_hits(lv.ceiling_layers, maps.ceil_hits);
    else add_hits(lv.mid_layers, maps.top_hits);
  });
  trace_free_space(cloud, scan_origins, maps);
}

// ---- complex: the candidates' lines and the closing lines, as a cell complex ---------------
plan::Complex plan_complex(const std::vector<Candidate>& cands, const PlanMaps& maps, const std::vector<Vec3d>& origins, const RoomOptions& opt) {
  const std::size_t ncell = maps.grid.size();
  std::vector<plan::Segment> segs;
  for (std::size_t k = 0; k < cands.size(); ++k) {
    const Candidate& c = cands[k];
    // A wall seen over a long stretch may continue unseen to a far corner (a door and a
    // column's shadow at its end): the longer the wall, the farther its line reaches.
    const double ext = opt.extend > 0 ? opt.extend + c.wall_len : 1e4;
    Vector2d a = -c.d * c.n + (c.lo - ext) * c.t, b = -c.d * c.n + (c.hi + ext) * c.t;
    clip_to_box(a, b, maps.grid);
    segs.push_back({{a.x(), a.y()}, {b.x(), b.y()}, static_cast<int>(k)});
  }
  // Closing lines: the box, in the longest wall's frame, of the walls' seen extents, the
  // floor seen and the scanners. A room seen from one side (a camera frame, an unscanned
  // stretch) closes there along edges with no wall, which the open-side warning reports; a
  // closed storey lies inside the box, so these lines only cut the outside.
  if (!cands.empty()) {
    const Candidate* lw = &cands[0];
    for (auto& c : cands)
      if (c.wall_len > lw->wall_len) lw = &c;
    const Vector2d t = lw->t, n = lw->n;
    double a0 = 1e300, a1 = -1e300, b0 = 1e300, b1 = -1e300;
    auto add = [&](const Vector2d& v) { a0 = std::min(a0, t.dot(v)), a1 = std::max(a1, t.dot(v)), b0 = std::min(b0, n.dot(v)), b1 = std::max(b1, n.dot(v)); };
    for (std::size_t k = 0; k < ncell; ++k)
      if (maps.floor_hits[k]) add(Vector2d(maps.grid.centre(k)[0], maps.grid.centre(k)[1]));
    for (auto& o : origins) add(Vector2d(o[0], o[1]));
    for (auto& c : cands) add(-c.d * c.n + c.lo * c.t), add(-c.d * c.n + c.hi * c.t);
    if (a0 < a1 && b0 < b1) {
      const double m = 2 * maps.grid.cell;
      int closing = 0;
      auto line = [&](Vector2d p, Vector2d q) {
        clip_to_box(p, q, maps.grid);
        // Each its own id (-2, -3, ...): a corner between two closing lines stays a corner.
        if ((q - p).norm() < 1e3) segs.push_back({{p.x(), p.y()}, {q.x(), q.y()}, -2 - closing++});  // else it misses the grid
      };
      for (double a : {a0 - m, a1 + m}) line(a * t - 1e4 * n, a * t + 1e4 * n);
      for (double b : {b0 - m, b1 + m}) line(b * n - 1e4 * t, b * n + 1e4 * t);
    }
  }
  return plan::build_complex(segs, maps.grid);
}

// ---- evidence: per face (seen inside, the cut's data costs), per edge (wall support) -------

Evidence gather_evidence(const plan::Complex& cx, const PlanMaps& maps, const std::vector<Candidate>& cands, const std::vector<Vec3d>& origins,
                         const RoomOptions& opt) {
  const std::size_t ncell = maps.grid.size();
  const int nf = static_cast<int>(cx.face_area.size());
  // Evidence per face: the share of its cells over floor, under ceiling, or crossed by rays.
  std::vector<double> cells(nf, 0), seen(nf, 0);
  for (std::size_t k = 0; k < ncell; ++k) {
    const int f = cx.cell_face[k];
    if (f < 0) continue;
    cells[f] += 1;
    // Floor, ceiling, a furniture top (the floor under a desk is hidden, the desk is indoors)
    // or free space from a scanner.
    if (maps.floor_hits[k] || maps.ceil_hits[k] || maps.top_hits[k] || maps.free_hits[k] >= 2) seen[f] += 1;
  }
  std::vector<double> cost_in(nf), cost_out(nf);
  std::vector<bool> forced(nf, false);
  std::vector<double> evidence(nf, 0);
  for (int f = 0; f < nf; ++f) {
    const double e = cells[f] > 0 ? seen[f] / cells[f] : 0.0;
    evidence[f] = e;
    const double A = cx.face_area[f];
    cost_in[f] = A * (1 - e), cost_out[f] = A * e;
  }
  for (auto& o : origins) {
    const long k = maps.grid.index(o[0], o[1]);
    if (k >= 0 && cx.cell_face[k] >= 0 && evidence[cx.cell_face[k]] > 0.3) forced[cx.cell_face[k]] = true;
  }
  // Wall support per edge: the share of its length on a candidate's barrier (seen, bridged, door);
  // and the most of it in any candidate's neck.
  std::vector<double> support(cx.edges.size(), 0), door_share(cx.edges.size(), 0), elen(cx.edges.size(), 0), neck_share(cx.edges.size(), 0),
      neck_width(cx.edges.size(), 0);
  std::vector<int> edge_cand(cx.edges.size(), -1);
  for (std::size_t k = 0; k < cx.edges.size(); ++k) {
    const plan::Edge& e = cx.edges[k];
    const P2 &p = cx.vertices[e.v0], &q = cx.vertices[e.v1];
    elen[k] = std::hypot(q[0] - p[0], q[1] - p[1]);
    if (elen[k] < 1e-9) continue;
    for (int ci : e.candidates) {
      if (ci < 0) {  // a closing line: no wall
        if (edge_cand[k] == -1) edge_cand[k] = ci;
        continue;
      }
      const Candidate& c = cands[ci];
      const double sp = c.t.dot(Vector2d(p[0], p[1])), sq = c.t.dot(Vector2d(q[0], q[1]));
      const double s = covered(c.barrier, sp, sq) / elen[k];
      if (s > support[k]) support[k] = s, edge_cand[k] = ci, door_share[k] = covered(c.doors, sp, sq) / elen[k];
      if (edge_cand[k] < 0) edge_cand[k] = ci;
      neck_share[k] = std::max(neck_share[k], covered(c.necks, sp, sq) / elen[k]);
      for (auto& g : c.necks)
        if (std::min(g[1], std::max(sp, sq)) - std::max(g[0], std::min(sp, sq)) > 0.5 * elen[k]) neck_width[k] = std::max(neck_width[k], g[1] - g[0]);
    }
  }
  std::vector<double> edge_cost(cx.edges.size());
  for (std::size_t k = 0; k < cx.edges.size(); ++k) edge_cost[k] = opt.smoothness * elen[k] * std::max(0.0, 1 - support[k]);
  return {std::move(cells), std::move(evidence), std::move(cost_in), std::move(cost_out), std::move(forced),   std::move(support),
          std::move(door_share), std::move(elen),    std::move(edge_cost), std::move(edge_cand), std::move(neck_share), std::move(neck_width)};
}

// ---- rooms: inside faces joined into regions -----------------------------------------------

}  // namespace

namespace storey_steps {
// Per region (indexed by its root face), its width: twice the largest distance from a cell
// of the region to a cell outside it, by a chamfer distance transform of the plan grid
// (cells on an edge take a neighbour's region).
std::vector<double> region_widths(const plan::Complex& cx, const plan::Grid& grid, const std::vector<bool>& in,
                                  const std::function<int(int)>& root) {
  const int nx = grid.nx, ny = grid.ny;
  std::vector<int> label(grid.size(), -1);
  for (std::size_t k = 0; k < grid.size(); ++k) {
    const int f = cx.cell_face[k];
    if (f >= 0 && in[f]) label[k] = root(f);
  }
  std::vector<int> filled = label;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const std::size_t k = static_cast<std::size_t>(j) * nx + i;
      if (label[k] >= 0 || cx.cell_face[k] >= 0) continue;  // outside, or on an edge
      for (auto [di, dj] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int a = i + di, b = j + dj;
        if (a >= 0 && b >= 0 && a < nx && b < ny && label[static_cast<std::size_t>(b) * nx + a] >= 0) {
          filled[k] = label[static_cast<std::size_t>(b) * nx + a];
          break;
        }
      }
    }
  constexpr float kInf = 1e9f;
  std::vector<float> dist(grid.size(), kInf);
  auto at = [&](int i, int j) -> int { return i < 0 || j < 0 || i >= nx || j >= ny ? -1 : filled[static_cast<std::size_t>(j) * nx + i]; };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int l = at(i, j);
      if (l < 0 || at(i - 1, j) != l || at(i + 1, j) != l || at(i, j - 1) != l || at(i, j + 1) != l) dist[static_cast<std::size_t>(j) * nx + i] = 0;
    }
  const float d1 = 1.0f, d2 = 1.41421356f;
  auto relax = [&](int i, int j, int a, int b, float w) {
    if (a < 0 || b < 0 || a >= nx || b >= ny) return;
    float& d = dist[static_cast<std::size_t>(j) * nx + i];
    d = std::min(d, dist[static_cast<std::size_t>(b) * nx + a] + w);
  };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) relax(i, j, i - 1, j, d1), relax(i, j, i, j - 1, d1), relax(i, j, i - 1, j - 1, d2), relax(i, j, i + 1, j - 1, d2);
  for (int j = ny - 1; j >= 0; --j)
    for (int i = nx - 1; i >= 0; --i) relax(i, j, i + 1, j, d1), relax(i, j, i, j + 1, d1), relax(i, j, i + 1, j + 1, d2), relax(i, j, i - 1, j + 1, d2);
  std::vector<double> width(cx.face_area.size(), 0);
  for (std::size_t k = 0; k < grid.size(); ++k)
    if (filled[k] >= 0) width[filled[k]] = std::max(width[filled[k]], 2 * (dist[k] + 0.5) * grid.cell);
  return width;
}

std::vector<Proto> join_rooms(const plan::Complex& cx, const plan::Grid& grid, const Evidence& ev, const std::vector<bool>& in, const RoomOptions& opt,
                              std::vector<int>& face_room, std::vector<std::size_t>& split_at, std::map<std::string, int>& discarded) {
  const auto& [cells, evidence, cost_in, cost_out, forced, support, door_share, elen, edge_cost, edge_cand, neck_share, neck_width] = ev;
  const int nf = static_cast<int>(cx.face_area.size());
  // Rooms: inside faces joined across edges that carry no wall (and no door).
  std::vector<int> parent(nf);
  std::iota(parent.begin(), parent.end(), 0);
  std::function<int(int)> root = [&](int a) { return parent[a] == a ? a : parent[a] = root(parent[a]); };
  // A weak strip along one wall whose other long side is a line drawn on from a wall
  // elsewhere (another wing's outer face 13 cm in front of an office wall, storey seed 5006;
  // the office wall across the corridor, 20 cm, seed 5001) is the room's floor, its evidence
  // low only because floor points next to walls and under a cabinet do not count: about half
  // its outline is wall. The inside of a wall has both faces (or, at a door, neither).
  std::vector<double> perim(nf, 0), walled(nf, 0);
  for (std::size_t k = 0; k < cx.edges.size(); ++k)
    for (int f : {cx.edges[k].left, cx.edges[k].right})
      if (f >= 0) perim[f] += elen[k], walled[f] += support[k] >= 0.5 ? elen[k] : 0.0;
  // A strip narrower than twice wall_margin may have no evidence at all: its floor points
  // are the wall's feet, and the rays stop short of the wall (storey seeds 5014, 5015: a
  // south office's wall line drawn on 8-9 cm in front of a north office's wall).
  auto strip = [&](int f) {
    const double w = perim[f] > 0 ? walled[f] / perim[f] : 0;
    const bool narrow = perim[f] > 0 && 2 * cx.face_area[f] / perim[f] < 2 * opt.wall_margin;
    return (evidence[f] >= 0.25 || narrow) && w >= 0.3 && w <= 0.6;
  };
  // A wall's seen run may stop a bin short of the wall it meets, and another line crossing there
  // leaves a few cm of unsupported edge at the corner: a gap that narrow between two walls is no
  // passage (a door is door_min_width or more), so it joins no rooms.
  std::vector<std::size_t> necks;  // edges in a neck, decided once the rest is joined
  std::vector<char> vwall(cx.vertices.size(), 0);
  for (std::size_t k = 0; k < cx.edges.size(); ++k)
    if (support[k] >= 0.5) vwall[cx.edges[k].v0] = vwall[cx.edges[k].v1] = 1;
  const double no_passage = 0.5 * opt.door_min_width;
  for (std::size_t k = 0; k < cx.edges.size(); ++k) {
    const plan::Edge& e = cx.edges[k];
    if (e.left < 0 || e.right < 0 || !in[e.left] || !in[e.right]) continue;
    if (support[k] >= 0.5) continue;
    if (elen[k] < no_passage && vwall[e.v0] && vwall[e.v1] && edge_cand[k] >= 0) continue;
    // A small face that is inside by its neighbours' pull, not by its own evidence (the
    // inside of a wall by a door), joins no room.
    // (A sliver with no cell centre in it has no evidence of its own and joins.)
    auto weak = [&](int f) { return cells[f] > 0 && evidence[f] < 0.5 && cx.face_area[f] < opt.min_room_area; };
    if ((weak(e.left) && !strip(e.left)) || (weak(e.right) && !strip(e.right))) continue;
    if (neck_share[k] >= 0.5) {
      necks.push_back(k);
      continue;
    }
    parent[root(e.left)] = root(e.right);
  }
  // Rooms are split at door-wide gaps in a wall line too (offices off an open area through
  // doors whose lintel is not seen), but only between two room-sized regions: the inside of
  // a wall at its doorway, or a closet of a square metre, joins across.
  // Nor where the passage is about as wide as the narrower region (a corridor going on round
  // its bend or into a lobby): a door is a constriction.
  {
    std::vector<double> area(nf, 0);
    for (int f = 0; f < nf; ++f)
      if (in[f]) area[root(f)] += cx.face_area[f];
    std::vector<double> wid = region_widths(cx, grid, in, root);
    const double room_sized = 2 * opt.min_room_area;
    for (std::size_t k : necks) {
      const int a = root(cx.edges[k].left), b = root(cx.edges[k].right);
      if (a == b) continue;
      double passage = 0;  // the widest neck between the two regions
      for (std::size_t q : necks) {
        const int qa = root(cx.edges[q].left), qb = root(cx.edges[q].right);
        if ((qa == a && qb == b) || (qa == b && qb == a)) passage = std::max(passage, neck_width[q]);
      }
      if (area[a] >= room_sized && area[b] >= room_sized && passage < 0.8 * std::min(wid[a], wid[b])) {
        split_at.push_back(k);
        continue;
      }
      parent[a] = b;
      area[b] += area[a];
      wid[b] = std::max(wid[a], wid[b]);
    }
  }
  std::map<int, std::vector<int>> comps;
  for (int f = 0; f < nf; ++f)
    if (in[f]) comps[root(f)].push_back(f);
  std::vector<Proto> protos;
  face_room.assign(nf, -1);
  for (auto& [r, fs] : comps) {
    Proto p;
    p.faces = fs;
    for (int f : fs) p.area += cx.face_area[f];
    if (p.area < opt.min_room_area) {
      ++discarded["plan region smaller than min_room_area (a door reveal, a sliver)"];
      continue;
    }
    for (int f : fs) face_room[f] = static_cast<int>(protos.size());
    protos.push_back(std::move(p));
  }
  return protos;
}
}  // namespace storey_steps

namespace {

// ---- outlines: each region's boundary as a polygon, one edge per wall ----------------------
void trace_outlines(const plan::Complex& cx, const Evidence& ev, const std::vector<bool>& in, const std::vector<int>& face_room,
                    const PlanMaps& maps, const RoomOptions& opt, std::vector<Proto>& protos) {
  const auto& [cells, evidence, cost_in, cost_out, forced, support, door_share, elen, edge_cost, edge_cand, neck_share, neck_width] = ev;
  // Each room's outline: its boundary edges chained counter-clockwise (room on the left);
  // the largest loop is the outline, smaller ones are holes (columns: clutter).
  for (int ri = 0; ri < static_cast<int>(protos.size()); ++ri) {
    Proto& p = protos[ri];
    std::multimap<int, std::pair<int, int>> out;  // from vertex → (to vertex, edge)
    for (std::size_t k = 0; k < cx.edges.size(); ++k) {
      const plan::Edge& e = cx.edges[k];
      const bool l = e.left >= 0 && face_room[e.left] == ri, r = e.right >= 0 && face_room[e.right] == ri;
      if (l == r) continue;
      if (l) out.insert({e.v0, {e.v1, static_cast<int>(k)}});
      else out.insert({e.v1, {e.v0, static_cast<int>(k)}});
    }
    std::vector<std::vector<std::pair<int, int>>> loops;  // (vertex, edge leaving it)
    while (!out.empty()) {
      auto it = out.begin();
      const int start = it->first;
      std::vector<std::pair<int, int>> loop;
      int v = start;
      while (true) {
        auto jt = out.find(v);
        if (jt == out.end()) break;
        loop.push_back({v, jt->second.second});
        const int nv = jt->second.first;
        out.erase(jt);
        v = nv;
        if (v == start) break;
      }
      if (loop.size() >= 3) loops.push_back(std::move(loop));
    }
    double best = 0;
    std::vector<std::pair<int, int>>* outline = nullptr;
    for (auto& l : loops) {
      std::vector<P2> poly;
      for (auto& [v, e] : l) poly.push_back(cx.vertices[v]);
      const double a = poly_area(poly);
      if (a > best) best = a, outline = &l;
    }
    if (!outline) continue;
    // An open side: outline edges to the outside with no wall seen on them (an unscanned
    // stretch, a room left through an open front); the room is closed along the plan's lines.
    for (auto& [v, e] : *outline) {
      const plan::Edge& ed = cx.edges[e];
      const int other = ed.left >= 0 && face_room[ed.left] == ri ? ed.right : ed.left;
      if ((other < 0 || !in[other]) && support[e] < 0.5 && door_share[e] < 0.5) {
        p.open_length += elen[e] * (1 - support[e]);
        // Just outside the edge (the room is on its left): scanner rays there saw on
        // through where no wall stands (floor alone may be a room the cut left out).
        P2 a = cx.vertices[ed.v0], b = cx.vertices[ed.v1];
        if (!(ed.left >= 0 && face_room[ed.left] == ri)) std::swap(a, b);
        const Vector2d A(a[0], a[1]), t = (Vector2d(b[0], b[1]) - A) / std::max(elen[e], 1e-9), out(t.y(), -t.x());
        const double step = maps.grid.cell;
        for (double u = 0.5 * step; u < elen[e]; u += step) {
          const Vector2d q = A + u * t + 1.5 * step * out;
          const long c = maps.grid.index(q.x(), q.y());
          if (c >= 0 && maps.free_hits[c] >= 2) p.seen_through += step;
        }
      }
      if (edge_cand[e] < -1) p.closed = true;
    }
    // Consecutive edges on one candidate are one wall; the polygon keeps the corners only.
    std::vector<int> ec;
    for (auto& [v, e] : *outline) ec.push_back(edge_cand[e]);
    const std::size_t m = outline->size();
    std::size_t start = 0;
    for (std::size_t i = 0; i < m; ++i)
      if (ec[i] != ec[(i + m - 1) % m]) { start = i; break; }
    for (std::size_t q = 0; q < m; ++q) {
      const std::size_t i = (start + q) % m;
      if (q == 0 || ec[i] != ec[(i + m - 1) % m]) {
        p.poly.push_back(cx.vertices[(*outline)[i].first]);
        p.edge_cands.push_back(ec[i]);
      }
    }
    storey_steps::simplify_outline(p.poly, p.edge_cands, opt.min_wall_length);
    // The outline starts at its lower-left corner (least x + y; within 5 cm, the lower one),
    // as the generator's rooms do: the loop above starts wherever the arrangement numbered
    // its vertices, so the same room's walls were numbered from different corners by inputs
    // a float rounding apart (a scan set as PLYs and as one E57).
    if (!p.poly.empty()) {
      std::size_t first = 0;
      for (std::size_t i = 1; i < p.poly.size(); ++i) {
        const double si = p.poly[i][0] + p.poly[i][1], sf = p.poly[first][0] + p.poly[first][1];
        if (si < sf - 0.05 || (si <= sf + 0.05 && p.poly[i][1] < p.poly[first][1])) first = i;
      }
      std::rotate(p.poly.begin(), p.poly.begin() + static_cast<std::ptrdiff_t>(first), p.poly.end());
      std::rotate(p.edge_cands.begin(), p.edge_cands.begin() + static_cast<std::ptrdiff_t>(first), p.edge_cands.end());
    }
  }
}

// ---- surfaces: per region a room with its floor, ceiling and walls -------------------------
void room_surfaces(const PointCloud& cloud, const std::vector<Plane>& planes, const Levels& lv, const PlanMaps& maps,
                   const std::vector<Candidate>& cands, const std::vector<Vec3d>& origins, const RoomOptions& opt, std::vector<Proto>& protos,
                   Storey& st, std::map<std::string, int>& discarded) {
  StoreySummary& sum = st.summary;
  // Surfaces per room.
  auto layer_fit = [&](const Layer& L, const std::vector<P2>& poly, std::vector<std::uint32_t>& idx) {
    for (int k : L.planes)
      for (auto i : planes[k].inliers) {
        const Vector3d q = pt(cloud, i);
        if (in_poly(poly, q.x(), q.y())) idx.push_back(i);
      }
  };
  std::vector<int> order(protos.size());
  std::iota(order.begin(), order.end(), 0);
  auto centroid = [&](const Proto& p) {
    double cxs = 0, cys = 0;
    for (auto& v : p.poly) cxs += v[0], cys += v[1];
    return P2{cxs / std::max<std::size_t>(1, p.poly.size()), cys / std::max<std::size_t>(1, p.poly.size())};
  };
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const P2 ca = centroid(protos[a]), cb = centroid(protos[b]);
    return std::make_pair(std::round(ca[1] / 2), ca[0]) < std::make_pair(std::round(cb[1] / 2), cb[0]);
  });
  for (int ri : order) {
    Proto& p = protos[ri];
    if (p.poly.size() < 3 || std::fabs(poly_area(p.poly)) < opt.min_room_area) continue;
    // A strip no wider than a wall (2 area / perimeter is a long strip's width) is the inside
    // of a thick wall between two rooms, inside by the rays and floor cells at its edges.
    {
      double per = 0;
      for (std::size_t k = 0; k < p.poly.size(); ++k) {
        const P2 &a = p.poly[k], &b = p.poly[(k + 1) % p.poly.size()];
        per += std::hypot(b[0] - a[0], b[1] - a[1]);
      }
      if (2 * std::fabs(poly_area(p.poly)) / per < opt.max_wall_thickness) {
        ++discarded["plan region no wider than a wall (the inside of a wall)"];
        continue;
      }
    }
    // A room the closing lines close must be unseen where it is open (behind a camera, past
    // a scan's end); seen through over a metre, it is open ground between facades.
    if (p.closed && p.seen_through > 1.0) {
      ++discarded["region closed only by the plan's box, seen through where no wall stands (open space, outdoors)"];
      continue;
    }
    if (storey_steps::seen_only_from_outside(p, origins)) {
      ++discarded["region open over a metre with no scanner in it (looked into from outside)"];
      continue;
    }
    RoomModel room;
    room.id = "R" + std::to_string(st.rooms.size() + 1);
    room.polygon = p.poly;
    if (p.open_length > 1.0) {
      char b[200];
      std::snprintf(b, sizeof b, "%s: %.1f m of its outline has no wall seen (an unscanned stretch or an open side); closed along the plan's lines there",
                    room.id.c_str(), p.open_length);
      room.summary.warnings.push_back(b);
    }
    // Floor: the storey's floor layers under the polygon; ceiling: the layer with the most points over it.
    std::vector<std::uint32_t> fidx;
    for (int li : lv.floor_layers) layer_fit(lv.layers[li], p.poly, fidx);
    if (fidx.size() < 10)
      for (int li : lv.floor_layers)
        for (int k : lv.layers[li].planes) fidx.insert(fidx.end(), planes[k].inliers.begin(), planes[k].inliers.end());
    std::sort(fidx.begin(), fidx.end());
    fidx.erase(std::unique(fidx.begin(), fidx.end()), fidx.end());
    int best_c = -1;
    std::size_t best_n = 0;
    std::vector<std::uint32_t> cidx;
    for (int li : lv.ceiling_layers) {
      std::vector<std::uint32_t> tmp;
      layer_fit(lv.layers[li], p.poly, tmp);
      if (tmp.size() > best_n) best_n = tmp.size(), best_c = li, cidx = std::move(tmp);
    }
    Fit ff = fit_points(cloud, fidx);
    if (ff.n.z() < 0) ff.n = -ff.n, ff.d = -ff.d;
    room.floor_z = -ff.d / ff.n.z() - (ff.n.x() * ff.c.x() + ff.n.y() * ff.c.y()) / ff.n.z();
    Vector3d cn(0, 0, -1);
    double cd = maps.ceil_default;
    std::optional<Fit> cf;
    if (best_c >= 0 && cidx.size() >= 10) {
      cf = fit_points(cloud, cidx);
      if (cf->n.z() > 0) cf->n = -cf->n, cf->d = -cf->d;
      cn = cf->n, cd = cf->d;
      room.ceiling_z = lv.layers[best_c].z;
    } else {
      room.ceiling_z = maps.ceil_default, room.ceiling_inferred = true;
      room.summary.warnings.push_back(room.id + ": no ceiling seen over the room: ceiling inferred at z = " + std::to_string(maps.ceil_default) +
                                      " from the wall tops (ceiling_inferred: true), no ceiling surface");
    }
    auto at_floor = [&](const P2& v) { return Vector3d(v[0], v[1], -(ff.n.x() * v[0] + ff.n.y() * v[1] + ff.d) / ff.n.z()); };
    auto at_ceil = [&](const P2& v) {
      return cf ? Vector3d(v[0], v[1], -(cn.x() * v[0] + cn.y() * v[1] + cd) / cn.z()) : Vector3d(v[0], v[1], maps.ceil_default);
    };
    const std::size_t nw = p.poly.size();
    for (std::size_t k = 0; k < nw; ++k) {
      const P2 &a = p.poly[k], &b = p.poly[(k + 1) % nw];
      RoomSurface w;
      w.kind = "wall";
      w.id = room.id + ".W" + std::to_string(k + 1);
      const int ci = p.edge_cands[k];
      Vector3d n = ci >= 0 ? cands[ci].n3 : Vector3d(-(b[1] - a[1]), b[0] - a[0], 0).normalized();
      double d = ci >= 0 ? cands[ci].d3 : -n.dot(Vector3d(a[0], a[1], 0));
      const Vector3d left(-(b[1] - a[1]), b[0] - a[0], 0);
      if (n.dot(left) < 0) n = -n, d = -d;
      w.normal = {n.x(), n.y(), n.z()}, w.d = d;
      w.unseen = ci < 0;
      if (ci >= 0) w.rms = cands[ci].rms, w.inliers = cands[ci].inliers.size(), w.inlier_indices = cands[ci].inliers, w.planes = cands[ci].planes;
      const Vector3d af = at_floor(a), bf = at_floor(b), ac = at_ceil(a), bc = at_ceil(b);
      w.corners = {{af.x(), af.y(), af.z()}, {ac.x(), ac.y(), ac.z()}, {bc.x(), bc.y(), bc.z()}, {bf.x(), bf.y(), bf.z()}};
      room.surfaces.push_back(std::move(w));
    }
    RoomSurface fl;
    fl.kind = "floor", fl.id = room.id + ".F";
    fl.normal = {ff.n.x(), ff.n.y(), ff.n.z()}, fl.d = ff.d, fl.rms = ff.rms, fl.inliers = fidx.size(), fl.inlier_indices = fidx;
    for (int li : lv.floor_layers) fl.planes.insert(fl.planes.end(), lv.layers[li].planes.begin(), lv.layers[li].planes.end());
    for (auto& v : p.poly) {
      const Vector3d q = at_floor(v);
      fl.corners.push_back({q.x(), q.y(), q.z()});
    }
    room.surfaces.push_back(std::move(fl));
    if (cf) {
      RoomSurface c;
      c.kind = "ceiling", c.id = room.id + ".C";
      c.normal = {cn.x(), cn.y(), cn.z()}, c.d = cd, c.rms = cf->rms, c.inliers = cidx.size(), c.inlier_indices = cidx;
      c.planes = lv.layers[best_c].planes;
      for (auto it = p.poly.rbegin(); it != p.poly.rend(); ++it) {
        const Vector3d q = at_ceil(*it);
        c.corners.push_back({q.x(), q.y(), q.z()});
      }
      room.surfaces.push_back(std::move(c));
    }
    room.summary.walls = static_cast<int>(nw);
    for (auto& w : room.summary.warnings) sum.warnings.push_back(w);
    st.rooms.push_back(std::move(room));
  }
}

// The candidate necks the split edges lie in, once each.
std::vector<std::pair<int, std::array<double, 2>>> split_necks(const plan::Complex& cx, const std::vector<Candidate>& cands,
                                                               const std::vector<std::size_t>& split_at) {
  std::vector<std::pair<int, std::array<double, 2>>> out;
  for (std::size_t k : split_at) {
    const plan::Edge& e = cx.edges[k];
    const P2 &p = cx.vertices[e.v0], &q = cx.vertices[e.v1];
    for (int ci : e.candidates) {
      if (ci < 0) continue;
      const double sm = cands[ci].t.dot(Vector2d(0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])));
      for (auto& g : cands[ci].necks)
        if (sm >= g[0] && sm <= g[1] && std::find(out.begin(), out.end(), std::make_pair(ci, g)) == out.end()) out.push_back({ci, g});
    }
  }
  return out;
}

}  // namespace

// ---- run ends: a wall stopping short of the wall it meets ----------------------------------
namespace storey_steps {
void close_run_ends(std::vector<Candidate>& cands, const RoomOptions& opt) {
  const double cross = std::cos(30 * M_PI / 180);
  std::vector<std::pair<int, std::array<double, 2>>> bars, necks;  // per candidate end, applied after
  for (int ci = 0; ci < static_cast<int>(cands.size()); ++ci) {
    const Candidate& c = cands[ci];
    // The wall at each end, door gaps and bridged gaps included (the barrier, sorted by
    // start, in contiguous stretches): a short stub (a door jamb's return) closes nothing,
    // but a wall's last 10 cm past its door do (storey seed 5404: an office's door leaf hid
    // its wall's last 50 cm to the corner, a passage into the corridor).
    double a = c.barrier.front()[0], b = c.barrier.front()[1], first = -1;
    for (std::size_t k = 1; k < c.barrier.size(); ++k) {
      if (c.barrier[k][0] <= b + 0.01) {
        b = std::max(b, c.barrier[k][1]);
        continue;
      }
      if (first < 0) first = b - a;
      a = c.barrier[k][0], b = c.barrier[k][1];
    }
    const double last = b - a;
    if (first < 0) first = last;  // one stretch
    for (int dir : {-1, 1}) {
      const double end = dir < 0 ? c.lo : c.hi;
      const double run = dir < 0 ? first : last;
      if (run < 0.2) continue;
      double best = 1e300;
      for (int oi = 0; oi < static_cast<int>(cands.size()); ++oi) {
        if (oi == ci) continue;
        const Candidate& o = cands[oi];
        const double tn = o.n.dot(c.t);
        if (std::fabs(c.t.dot(o.t)) > cross || std::fabs(tn) < 1e-9) continue;
        // Where c's line meets o's line, along c.
        const double s = (-o.d + c.d * o.n.dot(c.n)) / tn;
        const double g = dir * (s - end);
        if (g <= 0 || g > opt.door_max_width || g >= best) continue;
        const Vector2d q = -c.d * c.n + s * c.t;
        const double so = o.t.dot(q);
        if (covered(o.barrier, so - 0.1, so + 0.1) < 0.1) continue;  // o stands there
        best = g;
      }
      if (best > opt.door_max_width) continue;
      const std::array<double, 2> gap = dir < 0 ? std::array<double, 2>{end - best, end} : std::array<double, 2>{end, end + best};
      // Narrower than any door: no passage (the run's last points short of the corner, a
      // cabinet's side); door-wide: a passage by the corner that may split two rooms.
      if (best < opt.door_min_width) bars.push_back({ci, gap});
      else necks.push_back({ci, gap});
    }
  }
  for (auto& [ci, g] : necks) cands[ci].necks.push_back(g);
  for (auto& [ci, g] : bars) {
    Candidate& c = cands[ci];
    c.barrier.push_back(g);
    std::sort(c.barrier.begin(), c.barrier.end());
    c.lo = c.barrier.front()[0], c.hi = c.barrier.back()[1];
  }
}

// twin faces: a passage through a wall opens both its faces. Where a neck in one face lies
// behind the other face's seen wall (3 cm to max_wall_thickness behind, parallel), that part
// is wall hidden on this side (by a door's open leaf, a cupboard): bridged; where it lies
// behind the other face's door gap, it is that door. Corridor seed 5140: an office face hidden
// from its corner to its door's far jamb was a 1.4 m neck, and the office took in the wall.
void twin_faces(std::vector<Candidate>& cands, const RoomOptions& opt) {
  const double par = std::cos(5 * M_PI / 180);
  std::vector<std::vector<std::array<double, 2>>> new_bars(cands.size()), new_doors(cands.size()), new_necks(cands.size());
  std::vector<bool> touched(cands.size(), false);
  for (std::size_t ci = 0; ci < cands.size(); ++ci) {
    const Candidate& c = cands[ci];
    if (c.necks.empty()) continue;
    std::vector<std::array<double, 2>> keep = c.necks;
    for (std::size_t oi = 0; oi < cands.size(); ++oi) {
      const Candidate& o = cands[oi];
      if (oi == ci || std::fabs(c.n.dot(o.n)) < par) continue;
      // o's line, along c: the offset between the lines and o's intervals in c's s.
      const Vector2d po = -o.d * o.n;
      const double off = std::fabs(c.n.dot(po) + c.d);
      if (off < 0.03 || off > opt.max_wall_thickness) continue;
      auto to_c = [&](const std::array<double, 2>& g) {
        const double a = c.t.dot(po + g[0] * o.t), b = c.t.dot(po + g[1] * o.t);
        return std::array<double, 2>{std::min(a, b), std::max(a, b)};
      };
      // o's wall as seen (its wall bins), not as bridged.
      std::vector<std::array<double, 2>> wall_o, door_o;
      for (std::size_t b = 0; b < o.bins.size(); ++b)
        if (o.bins[b] == wall) wall_o.push_back(to_c({o.s0 + b * o.bin, o.s0 + (b + 1) * o.bin}));
      for (auto& g : o.doors) door_o.push_back(to_c(g));
      std::sort(wall_o.begin(), wall_o.end());
      std::sort(door_o.begin(), door_o.end());
      // The same wall: both faces seen together over a metre or more of it.
      double both = 0;
      for (auto& g : c.barrier) both += covered(wall_o, g[0], g[1]);
      if (both < 1.0) continue;
      std::vector<std::array<double, 2>> rest;
      for (auto& n : keep) {
        // Walk the neck in 1 cm steps: o's door, o's wall (not door), or neither.
        double s = n[0];
        int state = -1;
        double from = s;
        auto flush = [&](double to) {
          if (to - from < 1e-9) return;
          if (state == 2) new_doors[ci].push_back({from, to}), new_bars[ci].push_back({from, to});
          else if (state == 1) new_bars[ci].push_back({from, to});
          else rest.push_back({from, to});
        };
        for (; s < n[1] + 1e-9; s += 0.01) {
          const double m = std::min(s + 0.005, n[1]);
          const int st = covered(door_o, m - 1e-4, m + 1e-4) > 0 ? 2 : covered(wall_o, m - 1e-4, m + 1e-4) > 0 ? 1 : 0;
          if (st != state) {
            if (state >= 0) flush(s);
            state = st, from = s;
          }
        }
        flush(n[1]);
      }
      if (rest != keep) touched[ci] = true;
      keep = rest;
    }
    // What is left of a neck stays one if still door-wide; narrower it is no passage.
    for (auto& g : keep)
      if (g[1] - g[0] >= opt.door_min_width) new_necks[ci].push_back(g);
      else new_bars[ci].push_back(g), touched[ci] = true;
  }
  for (std::size_t ci = 0; ci < cands.size(); ++ci) {
    if (!touched[ci]) continue;
    Candidate& c = cands[ci];
    c.necks = new_necks[ci];
    for (auto& g : new_doors[ci]) c.doors.push_back(g);
    for (auto& g : new_bars[ci]) c.barrier.push_back(g);
    std::sort(c.barrier.begin(), c.barrier.end());
    std::sort(c.doors.begin(), c.doors.end());
    c.lo = c.barrier.front()[0], c.hi = c.barrier.back()[1];
  }
}

// ---- elements: one wall element per wall of the building -----------------------------------
void wall_elements(Storey& st, const RoomOptions& opt) {
  // Wall elements: facing walls of other rooms, parallel and a wall's thickness behind a face,
  // are one wall with it. Longest faces first, so a corridor's wall collects every office
  // face behind it and the wall between them is written once.
  struct WallRef {
    int room, surf;
    double len;
  };
  std::vector<WallRef> refs;
  auto seg_of = [&](const RoomSurface& s) { return std::array<Vector2d, 2>{Vector2d(s.corners[0][0], s.corners[0][1]), Vector2d(s.corners[3][0], s.corners[3][1])}; };
  for (int r = 0; r < static_cast<int>(st.rooms.size()); ++r)
    for (int s = 0; s < static_cast<int>(st.rooms[r].surfaces.size()); ++s)
      if (const RoomSurface& f = st.rooms[r].surfaces[s]; f.kind == "wall") {
        auto sg = seg_of(f);
        refs.push_back({r, s, (sg[1] - sg[0]).norm()});
      }
  std::stable_sort(refs.begin(), refs.end(), [](const WallRef& a, const WallRef& b) { return a.len > b.len; });
  std::vector<bool> used(refs.size(), false);
  for (std::size_t i = 0; i < refs.size(); ++i) {
    if (used[i]) continue;
    const RoomSurface& a = st.rooms[refs[i].room].surfaces[refs[i].surf];
    WallElement el;
    el.id = "WE" + std::to_string(st.walls.size() + 1);
    el.faces.push_back(a.id);
    used[i] = true;
    const auto sa = seg_of(a);
    const Vector2d na(a.normal[0], a.normal[1]);
    const Vector2d ta = (sa[1] - sa[0]).normalized();
    double u0 = 0, u1 = refs[i].len;
    std::vector<double> gaps;
    for (std::size_t j = i + 1; j < refs.size(); ++j) {
      if (used[j] || refs[j].room == refs[i].room) continue;
      const RoomSurface& b = st.rooms[refs[j].room].surfaces[refs[j].surf];
      const Vector2d nb(b.normal[0], b.normal[1]);
      if (na.dot(nb) > -std::cos(5 * M_PI / 180)) continue;
      const auto sb = seg_of(b);
      // b's face lies behind a (against a's normal), a wall's thickness away.
      const double gap = -(na.dot(0.5 * (sb[0] + sb[1])) + a.d);
      if (gap < 0.03 || gap > opt.max_wall_thickness) continue;
      double b0 = ta.dot(sb[0] - sa[0]), b1 = ta.dot(sb[1] - sa[0]);
      if (b0 > b1) std::swap(b0, b1);
      const double ov = std::min(refs[i].len, b1) - std::max(0.0, b0);
      if (ov < 0.5 * std::min(refs[i].len, b1 - b0)) continue;
      el.faces.push_back(b.id);
      gaps.push_back(gap);
      u0 = std::min(u0, b0), u1 = std::max(u1, b1);
      used[j] = true;
    }
    if (!gaps.empty()) {
      std::nth_element(gaps.begin(), gaps.begin() + gaps.size() / 2, gaps.end());
      el.thickness = gaps[gaps.size() / 2];
    }
    const Vector2d ea = sa[0] + u0 * ta, eb = sa[0] + u1 * ta;
    el.a = {ea.x(), ea.y()}, el.b = {eb.x(), eb.y()};
    st.walls.push_back(std::move(el));
  }
}

// ---- door gaps: the plan's passages between rooms ------------------------------------------
// open_gaps: (candidate, neck) pairs that split two rooms (no lintel seen: kind "open").
void door_gaps(Storey& st, const std::vector<Candidate>& cands, const std::vector<std::pair<int, std::array<double, 2>>>& open_gaps,
               const RoomOptions& opt) {
  // Door gaps: the rooms on both sides of each candidate's door gap.
  auto room_at = [&](const Vector2d& q) {
    for (std::size_t r = 0; r < st.rooms.size(); ++r)
      if (in_poly(st.rooms[r].polygon, q.x(), q.y())) return static_cast<int>(r);
    return -1;
  };
  auto add = [&](const Candidate& c, const std::array<double, 2>& g, const char* kind) {
    const Vector2d mid = -c.d * c.n + 0.5 * (g[0] + g[1]) * c.t;
    int ra = -1, rb = -1;
    for (double off = 0.15; off <= opt.max_wall_thickness + 0.4 && (ra < 0 || rb < 0); off += 0.1) {
      if (ra < 0) ra = room_at(mid + off * c.n);
      if (rb < 0) rb = room_at(mid - off * c.n);
    }
    if (ra < 0 && rb < 0) return;
    if (ra == rb) return;
    RoomLink l;
    l.kind = kind;
    l.a = ra >= 0 ? st.rooms[ra].id : st.rooms[rb].id;
    l.b = (ra >= 0 && rb >= 0) ? st.rooms[rb].id : "outside";
    l.at = {mid.x(), mid.y()};
    l.width = g[1] - g[0];
    bool dup = false;
    for (auto& o : st.links)
      if (std::hypot(o.at[0] - l.at[0], o.at[1] - l.at[1]) < opt.max_wall_thickness + 0.3 && ((o.a == l.a && o.b == l.b) || (o.a == l.b && o.b == l.a)))
        dup = true;
    if (!dup) st.links.push_back(l);
  };
  for (const Candidate& c : cands)
    for (auto& g : c.doors) add(c, g, "door");
  for (auto& [ci, g] : open_gaps) add(cands[ci], g, "open");
}

}  // namespace storey_steps

// The chain of steps; each above is one function with its result.
using namespace storey_steps;

Storey build_storey(const PointCloud& cloud, const PlanesResult& pr, const std::vector<std::optional<Vec3d>>& scan_origins, const RoomOptions& opt) {
  opt.check();
  std::vector<Vec3d> origins;
  for (auto& o : scan_origins)
    if (o) origins.push_back(*o);
  const double t0 = now_seconds();
  Storey st;
  StoreySummary& sum = st.summary;
  const auto& planes = pr.planes;
  sum.planes_in = static_cast<int>(planes.size());
  std::map<std::string, int> discarded;
  const double ce = std::cos(opt.angle_epsilon_deg * M_PI / 180), se = std::sin(opt.angle_epsilon_deg * M_PI / 180);
  std::vector<int> horiz, vert;
  for (int k = 0; k < static_cast<int>(planes.size()); ++k) {
    const double nz = std::fabs(planes[k].normal[2]);
    if (nz >= ce) horiz.push_back(k);
    else if (nz <= se) vert.push_back(k);
    else ++discarded["tilted (neither horizontal nor vertical)"];
  }
  sum.horizontal = static_cast<int>(horiz.size()), sum.vertical = static_cast<int>(vert.size());
  sum.other = sum.planes_in - sum.horizontal - sum.vertical;
  auto fail = [&](const std::string& what) { fail_storey(pr, what); };

  const Levels lv = find_levels(cloud, planes, horiz, origins, opt);
  if (lv.floor_layers.empty())
    fail(std::string("no interior found: no floor (no horizontal plane of at least ") + std::to_string(opt.min_floor_area) + " m²" +
         (origins.empty() ? "" : " under the scanners") + ")");
  sum.floor_z = lv.floor_z;
  if (vert.empty()) fail("no interior found: no vertical plane (wall) at all");
  PlanMaps maps = make_plan_maps(cloud, pr, lv, vert, origins, opt, sum);
  std::vector<Candidate> cands = find_candidates(cloud, planes, vert, maps, lv.floor_z, opt, discarded);
  close_run_ends(cands, opt);
  twin_faces(cands, opt);
  sum.candidates = static_cast<int>(cands.size());
  if (cands.size() < 3) fail("no interior found: only " + std::to_string(cands.size()) + " wall candidate(s) reach from floor to ceiling");
  add_coverage(cloud, planes, lv, cands, scan_origins, opt, maps);
  const plan::Complex cx = plan_complex(cands, maps, origins, opt);
  sum.faces = static_cast<int>(cx.face_area.size());
  const Evidence ev = gather_evidence(cx, maps, cands, origins, opt);
  for (auto& o : origins) st.scanners.push_back({o[0], o[1]});
  // Cut: inside or outside.
  const std::vector<bool> in = plan::cut_inside(cx, ev.cost_in, ev.cost_out, ev.edge_cost, ev.forced);
  sum.inside_faces = static_cast<int>(std::count(in.begin(), in.end(), true));
  std::vector<int> face_room;
  std::vector<std::size_t> split_at;  // neck edges that split two rooms
  std::vector<Proto> protos = join_rooms(cx, maps.grid, ev, in, opt, face_room, split_at, discarded);
  trace_outlines(cx, ev, in, face_room, maps, opt, protos);
  room_surfaces(cloud, planes, lv, maps, cands, origins, opt, protos, st, discarded);
  if (st.rooms.empty()) {
    std::string left_out;  // what the regions that were not rooms were
    for (auto& [why, n] : discarded)
      if (why.find("region") != std::string::npos) left_out += "; " + std::to_string(n) + " " + why;
    fail("no interior found: " + std::to_string(cands.size()) + " wall candidates and a floor at z = " + std::to_string(lv.floor_z) +
         " enclose no room (an open side, or no floor or ceiling between the walls" + left_out + ")");
  }
  wall_elements(st, opt);
  door_gaps(st, cands, split_necks(cx, cands, split_at), opt);
  sum.rooms = static_cast<int>(st.rooms.size());
  for (auto& [why, n] : discarded) sum.discarded.push_back({why, n});
  sum.seconds = now_seconds() - t0;
  return st;
}

void link_doors(Storey& st, const std::vector<DoorSeen>& doors, double max_wall_thickness) {
  auto room_at = [&](double x, double y, const std::string& not_this) {
    for (const auto& r : st.rooms)
      if (r.id != not_this && in_poly(r.polygon, x, y)) return r.id;
    return std::string();
  };
  std::vector<RoomLink> links;
  std::vector<bool> used(doors.size(), false);
  for (std::size_t i = 0; i < doors.size(); ++i) {
    if (used[i]) continue;
    const DoorSeen& d = doors[i];
    used[i] = true;
    RoomLink l;
    l.kind = "door", l.a = d.room, l.at = {d.centre[0], d.centre[1]}, l.width = d.width, l.openings = {d.opening};
    // Behind the wall: against its normal, past its thickness.
    for (double off = 0.1; off <= max_wall_thickness + 0.4 && l.b.empty(); off += 0.05)
      l.b = room_at(d.centre[0] - off * d.normal[0], d.centre[1] - off * d.normal[1], d.room);
    // The same door found on the other room's face.
    for (std::size_t j = i + 1; j < doors.size(); ++j)
      if (!used[j] && doors[j].room == l.b && std::hypot(doors[j].centre[0] - d.centre[0], doors[j].centre[1] - d.centre[1]) < max_wall_thickness + 0.3) {
        used[j] = true;
        l.openings.push_back(doors[j].opening);
        l.at = {(d.centre[0] + doors[j].centre[0]) / 2, (d.centre[1] + doors[j].centre[1]) / 2};
      }
    if (l.b.empty()) l.b = "outside";
    links.push_back(std::move(l));
  }
  for (const RoomLink& g : st.links) {
    bool explained = false;
    for (const RoomLink& l : links) explained = explained || std::hypot(l.at[0] - g.at[0], l.at[1] - g.at[1]) < max_wall_thickness + 0.6;
    if (!explained) links.push_back(g);
  }
  for (std::size_t k = 0; k < links.size(); ++k) links[k].id = "D" + std::to_string(k + 1);
  st.links = std::move(links);
}

}  // namespace roomtrace
