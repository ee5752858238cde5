#include "pipeline/room/room.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <unordered_map>

#include "pipeline/core/error.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/geometry2d/hull2d.hpp"

namespace roomtrace {
using Eigen::Vector2d;
using Eigen::Vector3d;

void RoomOptions::check() const {
  auto bad = [](const char* f, double v, const char* rule) {
    std::ostringstream s;
    s << "RoomOptions." << f << " = " << v << ": " << rule;
    throw OptionError(s.str());
  };
  if (!(angle_epsilon_deg > 0 && angle_epsilon_deg < 30)) bad("angle_epsilon_deg", angle_epsilon_deg, "must be within (0, 30) degrees");
  if (!(min_floor_area > 0)) bad("min_floor_area", min_floor_area, "must be positive");
  if (!(layer_merge > 0 && layer_merge < 1)) bad("layer_merge", layer_merge, "must be within (0, 1) m");
  if (!(alpha >= 0)) bad("alpha", alpha, "must be >= 0 (0 = automatic)");
  if (!(hull_cell > 0.005 && hull_cell < 1)) bad("hull_cell", hull_cell, "must be within (0.005, 1) m");
  if (!(max_gap >= 0)) bad("max_gap", max_gap, "must be >= 0 m");
  if (!(corner_gap >= 0)) bad("corner_gap", corner_gap, "must be >= 0 m (0 = never extend walls to a corner)");
  if (!(min_support > 0)) bad("min_support", min_support, "must be positive");
  if (!(merge_angle_deg > 0 && merge_angle_deg < 30)) bad("merge_angle_deg", merge_angle_deg, "must be within (0, 30) degrees");
  if (!(merge_offset > 0)) bad("merge_offset", merge_offset, "must be positive");
}

namespace {

Vector3d nrm(const Plane& p) { return {p.normal[0], p.normal[1], p.normal[2]}; }

bool inside(const std::vector<P2>& poly, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
    if ((poly[i][1] > y) != (poly[j][1] > y) && x < (poly[j][0] - poly[i][0]) * (y - poly[i][1]) / (poly[j][1] - poly[i][1]) + poly[i][0])
      in = !in;
  return in;
}

struct Layer {  // coplanar horizontal pieces
  double z = 0, area = 0;
  std::vector<int> planes;
  std::vector<P2> hull;
};

// A refit of a set of inliers (world frame): unit normal, d, rms.
struct Fit {
  Vector3d n, c;
  double d = 0, rms = 0;
};
Fit fit_points(const PointCloud& cloud, const std::vector<std::uint32_t>& idx) {
  const auto& o = cloud.offset();
  Vector3d mean = Vector3d::Zero();
  for (auto i : idx) {
    const float* p = cloud.local(i);
    mean += Vector3d(p[0], p[1], p[2]);
  }
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (auto i : idx) {
    const float* p = cloud.local(i);
    Vector3d d = Vector3d(p[0], p[1], p[2]) - mean;
    C += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Fit f;
  f.n = es.eigenvectors().col(0);
  f.rms = std::sqrt(std::max(0.0, es.eigenvalues()(0)) / idx.size());
  f.c = mean + Vector3d(o[0], o[1], o[2]);
  f.d = -f.n.dot(f.c);
  return f;
}

// Intersection of three planes n·p + d = 0; false when nearly degenerate.
bool intersect3(const Vector3d& n1, double d1, const Vector3d& n2, double d2, const Vector3d& n3, double d3, Vector3d& p) {
  Eigen::Matrix3d A;
  A.row(0) = n1, A.row(1) = n2, A.row(2) = n3;
  if (std::fabs(A.determinant()) < 1e-6) return false;
  p = A.colPivHouseholderQr().solve(Vector3d(-d1, -d2, -d3));
  return p.allFinite();
}

std::string plane_list(const PlanesResult& pr) {
  std::ostringstream s;
  for (std::size_t k = 0; k < pr.planes.size() && k < 12; ++k) {
    const auto& p = pr.planes[k];
    s << (k ? "; " : "") << "P" << k + 1 << " n=(" << std::fixed;
    s.precision(2);
    s << p.normal[0] << "," << p.normal[1] << "," << p.normal[2] << ") at (" << p.centroid[0] << "," << p.centroid[1] << "," << p.centroid[2]
      << ") " << p.inliers.size() << " pts";
  }
  if (pr.planes.size() > 12) s << "; ... " << pr.planes.size() - 12 << " more";
  if (pr.planes.empty()) s << "none";
  return s.str();
}

}  // namespace

RoomModel build_room(const PointCloud& cloud, const PlanesResult& pr, const std::vector<Vec3d>& origins, const RoomOptions& opt) {
  opt.check();
  const double t0 = now_seconds();
  RoomModel room;
  RoomSummary& sum = room.summary;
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

  // Horizontal layers: floor fragments (split by the blind disc, by furniture shadows) are one layer.
  std::sort(horiz.begin(), horiz.end(), [&](int a, int b) { return planes[a].centroid[2] < planes[b].centroid[2]; });
  std::vector<Layer> layers;
  for (int k : horiz) {
    const Plane& p = planes[k];
    if (layers.empty() || p.centroid[2] - layers.back().z > opt.layer_merge) layers.push_back(Layer{p.centroid[2], 0, {}, {}});
    Layer& L = layers.back();
    L.z = (L.z * L.area + p.centroid[2] * p.area) / (L.area + p.area + 1e-12);
    L.area += p.area;
    L.planes.push_back(k);
    for (auto& q : p.convex_hull) L.hull.push_back({q[0], q[1]});
  }
  for (auto& L : layers) L.hull = convex_hull_2d(L.hull);
  // Floor: the lowest large layer under a scanner (its hull covers the scanner); ceiling: the highest above.
  auto covers_scanner = [&](const Layer& L, bool below) {
    if (origins.empty()) return true;
    for (auto& o : origins)
      if ((below ? L.z < o[2] : L.z > o[2]) && inside(L.hull, o[0], o[1])) return true;
    return false;
  };
  int fl = -1, ce_i = -1;
  for (int i = 0; i < static_cast<int>(layers.size()); ++i)
    if (layers[i].area >= opt.min_floor_area && covers_scanner(layers[i], true)) { fl = i; break; }
  // A ceiling seen at all is seen over a good part of the room: cabinet and door tops at 2 m
  // in a scan without its ceiling are a few m², not a quarter of the floor.
  for (int i = static_cast<int>(layers.size()) - 1; i >= 0; --i)
    if (layers[i].area >= opt.min_floor_area && (fl < 0 || layers[i].area >= 0.25 * layers[fl].area) && covers_scanner(layers[i], false) &&
        (fl < 0 || layers[i].z > layers[fl].z + 1.5)) { ce_i = i; break; }
  std::vector<std::string> missing;
  if (fl < 0) missing.push_back("floor");
  if (ce_i < 0 && !opt.allow_missing_ceiling) missing.push_back("ceiling");
  auto fail = [&](const std::string& what) {
    throw RoomError("room: " + what + " (planes seen: " + plane_list(pr) + ")");
  };
  if (!missing.empty()) {
    std::string m;
    for (auto& s : missing) m += (m.empty() ? "" : " and ") + s;
    fail("no " + m + " found: no large horizontal plane " + (missing[0] == "floor" ? "under" : "over") + " the scanner" +
         (missing.size() > 1 ? "s" : ""));
  }
  auto layer_surface = [&](const Layer& L, const char* kind) {
    RoomSurface s;
    s.kind = kind;
    for (int k : L.planes) {
      s.planes.push_back(k);
      s.inlier_indices.insert(s.inlier_indices.end(), planes[k].inliers.begin(), planes[k].inliers.end());
    }
    std::sort(s.inlier_indices.begin(), s.inlier_indices.end());
    Fit f = fit_points(cloud, s.inlier_indices);
    if ((kind[0] == 'f') != (f.n.z() > 0)) f.n = -f.n, f.d = -f.d;  // into the room: up for the floor, down for the ceiling
    s.normal = {f.n.x(), f.n.y(), f.n.z()};
    s.d = f.d;
    s.rms = f.rms;
    s.inliers = s.inlier_indices.size();
    return s;
  };
  RoomSurface floor_s = layer_surface(layers[fl], "floor");
  double floor_area = 0;
  P2 floor_centre{0, 0};
  {
    const auto& h = layers[fl].hull;
    double cx = 0, cy = 0;
    for (std::size_t i = 0, j = h.size() - 1; i < h.size(); j = i++) {
      const double c = h[j][0] * h[i][1] - h[i][0] * h[j][1];
      floor_area += c / 2, cx += (h[j][0] + h[i][0]) * c, cy += (h[j][1] + h[i][1]) * c;
    }
    if (std::fabs(floor_area) > 1e-9) floor_centre = {cx / (6 * floor_area), cy / (6 * floor_area)};
    floor_area = std::fabs(floor_area);
  }
  std::optional<RoomSurface> ceil_s;
  if (ce_i >= 0) ceil_s = layer_surface(layers[ce_i], "ceiling");
  for (int i = 0; i < static_cast<int>(layers.size()); ++i)
    if (i != fl && i != ce_i) discarded["horizontal, not floor or ceiling (furniture)"] += static_cast<int>(layers[i].planes.size());
  const double floor_z = layers[fl].z;
  double top = ceil_s ? layers[ce_i].z : floor_z;
  if (!ceil_s) {  // no ceiling: the walls end where their points end
    std::vector<double> zs;
    for (int k : vert)
      for (auto i : planes[k].inliers) zs.push_back(cloud.offset()[2] + cloud.local(i)[2]);
    if (!zs.empty()) {
      std::nth_element(zs.begin(), zs.begin() + zs.size() * 98 / 100, zs.end());
      top = zs[zs.size() * 98 / 100];
    }
    sum.warnings.push_back("no ceiling found (no large horizontal plane over the scanner): the room is open at the top, walls end at z = " +
                           std::to_string(top));
  }
  const double H = top - floor_z;
  if (H < 1.0) fail("floor and ceiling only " + std::to_string(H) + " m apart");

  // Project the vertical planes' points in an upper band (above doors and windows, where walls
  // are continuous and furniture rarely reaches) onto a grid; the alpha shape of the occupied
  // cells is the room outline, and the planes that carry its boundary are the wall candidates.
  // Walls are looked for in a band under the ceiling first (above doors and windows, where
  // walls are continuous and furniture rarely reaches); where pipes or beams hide that band,
  // in taller bands down to the floor.
  const double alpha = opt.alpha > 0 ? opt.alpha : std::max(0.25, 6 * opt.hull_cell);
  sum.alpha = alpha;
  std::map<std::string, int> band_discarded;
  int band_pieces = 0;
  auto walls_in_band = [&](double z0, double z1) {
    band_discarded.clear();
    std::unordered_map<std::uint64_t, std::map<int, int>> grid;  // cell → points per plane
    const auto& off = cloud.offset();
    auto key = [](std::int64_t a, std::int64_t b) { return (static_cast<std::uint64_t>(a + (1 << 30)) << 32) | static_cast<std::uint64_t>(b + (1 << 30)); };
    auto vote = [&](double x, double y, int plane) {
      ++grid[key(static_cast<std::int64_t>(std::floor(x / opt.hull_cell)), static_cast<std::int64_t>(std::floor(y / opt.hull_cell)))][plane];
    };
    for (int k : vert) {
      int in_band = 0;
      for (auto i : planes[k].inliers) {
        const float* p = cloud.local(i);
        const double z = off[2] + p[2];
        if (z < z0 || z > z1) continue;
        vote(off[0] + p[0], off[1] + p[1], k);
        ++in_band;
      }
      if (in_band == 0) ++band_discarded["vertical, below the wall band (furniture)"];
    }
    // A wall interrupted in the band (a column's shadow over a door, a pipe) would open the
    // ring: coplanar pieces are bridged along their common line across gaps up to max_gap.
    struct Line {
      Vector2d n;     // unit horizontal normal
      double d;       // n·p + d = 0
      double s0, s1;  // extent along the line (1st-99th percentile of the band points)
      int plane;
    };
    std::vector<Line> lines;
    auto vote_along = [&](const Line& l, double from, double to, int plane) {  // cells on l's line, from..to along it
      const Vector2d t(-l.n.y(), l.n.x());
      for (double sg = from; sg <= to; sg += opt.hull_cell * 0.5) {
        const Vector2d q = -l.d * l.n + sg * t;
        vote(q.x(), q.y(), plane);
      }
    };
    {
      for (int k : vert) {
        const Vector3d n3 = nrm(planes[k]);
        Vector2d nh(n3.x(), n3.y());
        const double len = nh.norm();
        nh /= len;
        const Vector2d t(-nh.y(), nh.x());
        std::vector<double> sv;
        for (auto i : planes[k].inliers) {
          const float* p = cloud.local(i);
          const double z = off[2] + p[2];
          if (z >= z0 && z <= z1) sv.push_back(t.dot(Vector2d(off[0] + p[0], off[1] + p[1])));
        }
        if (sv.size() < 10) continue;
        std::sort(sv.begin(), sv.end());
        lines.push_back({nh, planes[k].d / len, sv[sv.size() / 100], sv[sv.size() * 99 / 100], k});
      }
      const double ma2 = std::cos(opt.merge_angle_deg * M_PI / 180);
      for (std::size_t a = 0; a < lines.size(); ++a)
        for (std::size_t b = a + 1; b < lines.size(); ++b) {
          const Line &la = lines[a], &lb = lines[b];
          const double dot = la.n.dot(lb.n);
          if (std::fabs(dot) < ma2) continue;
          if (std::fabs(la.d - (dot > 0 ? lb.d : -lb.d)) > opt.merge_offset) continue;
          const double b0 = dot > 0 ? lb.s0 : -lb.s1, b1 = dot > 0 ? lb.s1 : -lb.s0;  // b's direction may run the other way
          const double g0 = std::min(la.s1, b1), g1 = std::max(la.s0, b0);            // the gap between them
          // A wall is mostly wall: a gap longer than both pieces together is no door or column
          // shadow but open room (two cabinet fronts that happen to be coplanar).
          if (g1 <= g0 || g1 - g0 > opt.max_gap || g1 - g0 > (la.s1 - la.s0) + (lb.s1 - lb.s0)) continue;
          vote_along(la, g0, g1, planes[la.plane].inliers.size() >= planes[lb.plane].inliers.size() ? la.plane : lb.plane);
        }
    }
    // Walls project to lines one cell wide, which have no area for an alpha shape: dilate the
    // occupied cells by one (closing small gaps at corners too), each new cell owned by its
    // strongest neighbour. The room outline is then the inner boundary of a ring.
    std::vector<P2> pts;
    std::vector<int> owner;
    std::vector<std::vector<int>> loops;
    auto loop_area = [&](const std::vector<int>& l) {
      double a2 = 0;
      for (std::size_t i = 0, j = l.size() - 1; i < l.size(); j = i++) a2 += pts[l[j]][0] * pts[l[i]][1] - pts[l[i]][0] * pts[l[j]][1];
      return std::fabs(a2) / 2;
    };
    // The room side of the ring: the smallest loop around a scanner (around the floor's centre
    // when no scanner position is known) that is room-sized, not a sliver around a broken ring.
    std::vector<P2> refs;
    for (auto& o : origins) refs.push_back({o[0], o[1]});
    if (refs.empty()) refs.push_back(floor_centre);
    const std::vector<int>* outline = nullptr;
    auto find_outline = [&] {
      std::map<std::uint64_t, std::pair<int, int>> cells;  // key → (owner plane, owner votes)
      for (auto& [k, votes] : grid) {
        auto best = std::max_element(votes.begin(), votes.end(), [](auto& x, auto& y) { return x.second < y.second; });
        const std::int64_t cx = static_cast<std::int64_t>(k >> 32) - (1 << 30), cy = static_cast<std::int64_t>(k & 0xffffffffu) - (1 << 30);
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy) {
            auto& slot = cells[key(cx + dx, cy + dy)];
            const int v = (dx || dy) ? best->second : best->second + 1000000;  // a cell's own points win over neighbours
            if (v > slot.second) slot = {best->first, v};
          }
      }
      pts.clear(), owner.clear();
      for (auto& [k, o] : cells) {
        const std::int64_t cx = static_cast<std::int64_t>(k >> 32) - (1 << 30), cy = static_cast<std::int64_t>(k & 0xffffffffu) - (1 << 30);
        pts.push_back({(cx + 0.5) * opt.hull_cell, (cy + 0.5) * opt.hull_cell});
        owner.push_back(o.first);
      }
      loops = alpha_shape_index_loops(pts, alpha * alpha);
      outline = nullptr;
      for (auto& l : loops) {
        std::vector<P2> poly;
        for (int i : l) poly.push_back(pts[i]);
        bool has = false;
        for (auto& o : refs) has = has || inside(poly, o[0], o[1]);
        if (has && loop_area(l) >= 0.3 * floor_area && (!outline || loop_area(l) < loop_area(*outline))) outline = &l;
      }
    };
    find_outline();
    // A corner nobody saw (RGB-D sweeps miss corners; a cabinet hides one) leaves the ring open:
    // two long, clearly non-parallel walls that both end short of their meeting point are
    // extended to it, when each extension is at most corner_gap long.
    if (!outline && opt.corner_gap > 0) {
      const double cos_min = std::cos(45 * M_PI / 180);
      int added = 0;
      for (std::size_t a = 0; a < lines.size(); ++a)
        for (std::size_t b = a + 1; b < lines.size(); ++b) {
          const Line &la = lines[a], &lb = lines[b];
          if (la.s1 - la.s0 < 1.0 || lb.s1 - lb.s0 < 1.0 || std::fabs(la.n.dot(lb.n)) > cos_min) continue;
          Eigen::Matrix2d A;
          A << la.n.x(), la.n.y(), lb.n.x(), lb.n.y();
          const Vector2d X = A.inverse() * Vector2d(-la.d, -lb.d);
          // Along each line: from its nearer end to X, which must lie beyond that end.
          auto reach = [&](const Line& l, double& from, double& to) {
            const Vector2d t(-l.n.y(), l.n.x());
            const double sx = t.dot(X);
            if (sx > l.s1) from = l.s1, to = sx;
            else if (sx < l.s0) from = sx, to = l.s0;
            else from = to = sx;  // X within the wall's extent: nothing to add on this one
            return to - from <= opt.corner_gap && (sx > l.s1 - 0.1 || sx < l.s0 + 0.1);
          };
          double fa, ta, fb, tb;
          if (!reach(la, fa, ta) || !reach(lb, fb, tb)) continue;
          if (ta - fa < opt.hull_cell && tb - fb < opt.hull_cell) continue;  // they meet already
          vote_along(la, fa, ta, la.plane);
          vote_along(lb, fb, tb, lb.plane);
          ++added;
        }
      if (added) find_outline();
    }
    std::map<int, double> support;  // plane → outline length it carries
    struct Step {
      int plane;
      double len, pos;  // outline length, position along the walk
    };
    std::vector<Step> seq;  // the walk along the outline, in order
    double min_support = opt.min_support;
    if (outline) {
      double perimeter = 0;
      // Start the walk where the owner changes, so no piece wraps around the loop's start.
      const std::size_t m = outline->size();
      std::size_t start = 0;
      for (std::size_t e = 0; e < m; ++e)
        if (owner[(*outline)[e]] != owner[(*outline)[(e + m - 1) % m]]) { start = e; break; }
      for (std::size_t q = 0; q < m; ++q) {
        const std::size_t e = (start + q) % m;
        const int a = (*outline)[e], b = (*outline)[(e + 1) % m];
        const double len = std::hypot(pts[b][0] - pts[a][0], pts[b][1] - pts[a][1]);
        if (owner[a] == owner[b]) {
          support[owner[a]] += len;
          seq.push_back({owner[a], len, perimeter + len / 2});
        }
        perimeter += len;
      }
    } else {
      // The ring is broken (occlusion at a corner): no closed outline. Fall back to what the
      // reference point sees: in each half-degree of azimuth the nearest band cell's plane
      // carries the arc it spans. Clutter faces are short, so a longer minimum support.
      const int nb = 720;
      std::vector<int> own(nb, -1);
      std::vector<double> dist(nb, 1e300);
      const P2 ref = refs[0];
      for (std::size_t i = 0; i < pts.size(); ++i) {
        const double dx = pts[i][0] - ref[0], dy = pts[i][1] - ref[1], r = std::hypot(dx, dy);
        double ang = std::atan2(dy, dx);
        if (ang < 0) ang += 2 * M_PI;
        const int b = std::min(nb - 1, static_cast<int>(ang / (2 * M_PI) * nb));
        if (r < dist[b]) dist[b] = r, own[b] = owner[i];
      }
      int start = 0;
      for (int b = 0; b < nb; ++b)
        if (own[b] != own[(b + nb - 1) % nb]) { start = b; break; }
      for (int q = 0; q < nb; ++q) {
        const int b = (start + q) % nb;
        if (own[b] < 0) continue;
        const double len = dist[b] * 2 * M_PI / nb;
        support[own[b]] += len;
        seq.push_back({own[b], len, static_cast<double>(q)});
      }
      min_support = std::max(opt.min_support, 0.5);
    }
    // Wall pieces ordered along the outline; merged when coplanar and adjacent.
    struct Piece {
      int plane;
      double pos, support;
    };
    // Contiguous runs of one plane along the walk are the pieces: a plane seen in two places
    // (on both sides of a column) gives two, each at its own position, never an average
    // between them that would put it out of order.
    std::vector<Piece> runs, pieces;
    for (std::size_t i = 0; i < seq.size();) {
      std::size_t j = i;
      double len = 0, at = 0;
      for (; j < seq.size() && seq[j].plane == seq[i].plane; ++j) len += seq[j].len, at += seq[j].pos * seq[j].len;
      runs.push_back({seq[i].plane, at / len, len});
      i = j;
    }
    // A short run between two runs of one wall (a column, a pipe, a shelf end in front of
    // it) interrupts that wall; it is no wall of its own.
    const double ma_run = std::cos(opt.merge_angle_deg * M_PI / 180);
    auto same_wall = [&](int a, int b) {
      if (a == b) return true;
      const double dot = nrm(planes[a]).dot(nrm(planes[b]));
      return std::fabs(dot) >= ma_run &&
             std::fabs(nrm(planes[a]).dot(Vector3d(planes[b].centroid[0], planes[b].centroid[1], planes[b].centroid[2])) + planes[a].d) <= opt.merge_offset;
    };
    for (bool changed = true; changed && runs.size() > 3;) {
      changed = false;
      for (std::size_t i = 0; i < runs.size() && runs.size() > 3; ++i) {
        const std::size_t a = (i + runs.size() - 1) % runs.size(), b = (i + 1) % runs.size();
        if (runs[i].support < 1.0 && same_wall(runs[a].plane, runs[b].plane) && runs[a].support > runs[i].support &&
            runs[b].support > runs[i].support) {
          runs.erase(runs.begin() + static_cast<std::ptrdiff_t>(i));
          changed = true;
          break;
        }
      }
    }
    for (auto& r : runs)
      if (r.support >= min_support) pieces.push_back(r);
    for (int k : vert)
      if (!support.count(k) || support[k] < min_support) ++band_discarded["vertical, not on the room outline (clutter or outside)"];
    std::sort(pieces.begin(), pieces.end(), [](auto& a, auto& b) { return a.pos < b.pos; });
    band_pieces = static_cast<int>(pieces.size());
    std::vector<std::vector<int>> walls;  // groups of plane indices
    for (auto& pc : pieces) {
      if (!walls.empty() && same_wall(walls.back().front(), pc.plane)) {
        walls.back().push_back(pc.plane);
        continue;
      }
      walls.push_back({pc.plane});
    }
    // The outline is a loop: the last group may continue the first.
    if (walls.size() > 1) {
      if (same_wall(walls.back().front(), walls.front().front())) {
        walls.front().insert(walls.front().end(), walls.back().begin(), walls.back().end());
        walls.pop_back();
      }
    }
    // Clutter that survives into the outline (a shelf reaching the ceiling band hides the wall
    // behind it): (1) a wall between two pieces of one wall is in front of it (a column, a
    // shelf's side) and goes, the pieces join; (2) two consecutive walls that are parallel
    // but apart, with nothing between to join them, cannot meet in a corner: the one nearer
    // the room's centre is the clutter face, the wall behind it is kept.
    const double par = std::cos(10 * M_PI / 180);
    const Vector2d ctr(floor_centre[0], floor_centre[1]);
    auto inner_dist = [&](int k) {
      const Vector3d n = nrm(planes[k]);
      return std::fabs(n.x() * ctr.x() + n.y() * ctr.y() + n.z() * floor_z + planes[k].d);
    };
    for (bool changed = true; changed && walls.size() > 3;) {
      changed = false;
      const std::size_t nw = walls.size();
      for (std::size_t i = 0; i < nw && !changed; ++i) {
        const std::size_t a = (i + nw - 1) % nw, b = (i + 1) % nw;
        if (same_wall(walls[a].front(), walls[b].front()) && !same_wall(walls[a].front(), walls[i].front())) {
          band_discarded["vertical, in front of a wall (column, shelf side)"] += static_cast<int>(walls[i].size());
          walls[a].insert(walls[a].end(), walls[b].begin(), walls[b].end());
          const std::size_t lo = std::min(i, b), hi = std::max(i, b);
          walls.erase(walls.begin() + static_cast<std::ptrdiff_t>(hi));
          walls.erase(walls.begin() + static_cast<std::ptrdiff_t>(lo));
          changed = true;
        }
      }
      for (std::size_t i = 0; i < nw && !changed; ++i) {
        const std::size_t b = (i + 1) % nw;
        if (std::fabs(nrm(planes[walls[i].front()]).dot(nrm(planes[walls[b].front()]))) < par) continue;
        const std::size_t drop = inner_dist(walls[i].front()) < inner_dist(walls[b].front()) ? i : b;
        band_discarded["vertical, parallel face in front of a wall (shelf, cabinet)"] += static_cast<int>(walls[drop].size());
        walls.erase(walls.begin() + static_cast<std::ptrdiff_t>(drop));
        changed = true;
      }
    }
    return walls;
  };
  // Walls and corners from the outline of a band; an outline that makes no valid room (too few
  // walls, a corner far outside the walls) sends the search to the next, taller band.
  const Vector3d fn(floor_s.normal[0], floor_s.normal[1], floor_s.normal[2]);
  Vector3d cn(0, 0, -1);
  double cd = top;
  if (ceil_s) cn = Vector3d(ceil_s->normal[0], ceil_s->normal[1], ceil_s->normal[2]), cd = ceil_s->d;
  std::vector<RoomSurface> wall_s;
  std::vector<Vector3d> cf, cc;
  auto assemble = [&](const std::vector<std::vector<int>>& walls) -> std::string {
    wall_s.clear();
    // Refit each wall: on the union when its pieces agree within 1 cm, else keep the largest
    // piece (a closed door leaf 4 cm behind the wall must not pull it).
    for (auto& g : walls) {
      RoomSurface s;
      s.kind = "wall";
      s.planes = g;
      int biggest = g[0];
      for (int k : g)
        if (planes[k].inliers.size() > planes[biggest].inliers.size()) biggest = k;
      std::vector<std::uint32_t> idx;
      bool agree = true;
      for (int k : g) {
        const Plane& b = planes[k];
        if (std::fabs(nrm(planes[biggest]).dot(Vector3d(b.centroid[0], b.centroid[1], b.centroid[2])) + planes[biggest].d) > 0.01) agree = false;
      }
      for (int k : g)
        if (agree || k == biggest) idx.insert(idx.end(), planes[k].inliers.begin(), planes[k].inliers.end());
      std::sort(idx.begin(), idx.end());
      Fit f = fit_points(cloud, idx);
      s.normal = {f.n.x(), f.n.y(), f.n.z()};
      s.d = f.d;
      s.rms = f.rms;
      s.inliers = idx.size();
      s.inlier_indices = std::move(idx);
      wall_s.push_back(std::move(s));
    }
    // Corners: each wall with the next along the outline, and with floor and ceiling.
    const std::size_t nw = wall_s.size();
    cf.assign(nw, Vector3d::Zero()), cc.assign(nw, Vector3d::Zero());  // corner k: between wall k-1 and wall k
    for (std::size_t k = 0; k < nw; ++k) {
      const RoomSurface &a = wall_s[(k + nw - 1) % nw], &b = wall_s[k];
      Vector3d na(a.normal[0], a.normal[1], a.normal[2]), nb(b.normal[0], b.normal[1], b.normal[2]);
      if (!intersect3(na, a.d, nb, b.d, fn, floor_s.d, cf[k]) || !intersect3(na, a.d, nb, b.d, cn, cd, cc[k]))
        return "walls " + std::to_string((k + nw - 1) % nw + 1) + " and " + std::to_string(k + 1) + " are parallel: no corner between them";
    }
    // Corners must lie near the walls' points: two consecutive walls nearly parallel meet far away.
    {
      const auto& o = cloud.offset();
      double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
      for (const auto& w : wall_s)
        for (auto i : w.inlier_indices) {
          const float* p = cloud.local(i);
          x0 = std::min(x0, o[0] + p[0]), x1 = std::max(x1, o[0] + p[0]), y0 = std::min(y0, o[1] + p[1]), y1 = std::max(y1, o[1] + p[1]);
        }
      const double margin = 1.0;
      for (std::size_t k = 0; k < nw; ++k)
        if (cf[k].x() < x0 - margin || cf[k].x() > x1 + margin || cf[k].y() < y0 - margin || cf[k].y() > y1 + margin)
          return "the corner of walls " + std::to_string((k + nw - 1) % nw + 1) + " and " + std::to_string(k + 1) +
                 " lies outside the walls' extent (a wall is missing between them)";
    }
    return {};
  };
  std::string why;
  const double bands[][2] = {{std::max(floor_z + 0.5 * H, top - 0.4), top - 0.05},
                             {floor_z + 0.3 * H, top - 0.05},
                             {floor_z + 0.05, top - 0.05}};
  for (const auto& band : bands) {
    const std::vector<std::vector<int>> walls = walls_in_band(band[0], band[1]);
    sum.band = {band[0], band[1]};
    sum.wall_pieces = band_pieces;
    why = walls.size() < 3 ? "only " + std::to_string(walls.size()) + " wall(s) found on the outline, at least 3 needed" : assemble(walls);
    if (why.empty()) break;
  }
  for (auto& [w, n] : band_discarded) discarded[w] += n;
  if (!why.empty()) fail(why);
  sum.walls = static_cast<int>(wall_s.size());
  const std::size_t nw = wall_s.size();
  std::vector<P2> poly;
  for (auto& c : cf) poly.push_back({c.x(), c.y()});
  double area2 = 0;
  for (std::size_t i = 0, j = nw - 1; i < nw; j = i++) area2 += poly[j][0] * poly[i][1] - poly[i][0] * poly[j][1];
  if (area2 < 0) {  // make the outline counter-clockwise: walls reversed, corner j was corner n - j
    std::reverse(wall_s.begin(), wall_s.end());
    std::vector<Vector3d> f2(nw), c2(nw);
    for (std::size_t j = 0; j < nw; ++j) f2[j] = cf[(nw - j) % nw], c2[j] = cc[(nw - j) % nw];
    cf.swap(f2), cc.swap(c2);
    poly.clear();
    for (auto& c : cf) poly.push_back({c.x(), c.y()});
  }
  for (std::size_t k = 0; k < nw; ++k) {
    RoomSurface& w = wall_s[k];
    const Vector3d a_f = cf[k], b_f = cf[(k + 1) % nw], a_c = cc[k], b_c = cc[(k + 1) % nw];
    // Normal into the room: towards the inside of the counter-clockwise outline (its left side).
    Vector3d dir = b_f - a_f;
    Vector3d left(-dir.y(), dir.x(), 0);
    Vector3d n(w.normal[0], w.normal[1], w.normal[2]);
    if (n.dot(left) < 0) n = -n, w.d = -w.d;
    w.normal = {n.x(), n.y(), n.z()};
    w.corners = {{a_f.x(), a_f.y(), a_f.z()}, {a_c.x(), a_c.y(), a_c.z()}, {b_c.x(), b_c.y(), b_c.z()}, {b_f.x(), b_f.y(), b_f.z()}};
    w.id = room.id + ".W" + std::to_string(k + 1);
  }
  for (auto& c : cf) floor_s.corners.push_back({c.x(), c.y(), c.z()});
  floor_s.id = room.id + ".F";
  room.floor_z = floor_z;
  for (auto& p : poly) room.polygon.push_back(p);
  room.surfaces = std::move(wall_s);
  room.surfaces.push_back(std::move(floor_s));
  if (ceil_s) {
    for (auto it = cc.rbegin(); it != cc.rend(); ++it) ceil_s->corners.push_back({it->x(), it->y(), it->z()});
    ceil_s->id = room.id + ".C";
    room.ceiling_z = layers[ce_i].z;
    room.surfaces.push_back(std::move(*ceil_s));
  }
  for (auto& [why, n] : discarded) sum.discarded.push_back({why, n});
  sum.seconds = now_seconds() - t0;
  return room;
}

}  // namespace roomtrace
