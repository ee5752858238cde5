#include "pipeline/geometry2d/hull2d.hpp"

#include <CGAL/Alpha_shape_2.h>
#include <CGAL/Alpha_shape_face_base_2.h>
#include <CGAL/Alpha_shape_vertex_base_2.h>
#include <CGAL/Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/convex_hull_2.h>

#include <algorithm>
#include <cmath>
#include <map>

namespace roomtrace {
namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Vb0 = CGAL::Triangulation_vertex_base_with_info_2<int, K>;
using Vb = CGAL::Alpha_shape_vertex_base_2<K, Vb0>;
using Fb = CGAL::Alpha_shape_face_base_2<K>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Dt = CGAL::Delaunay_triangulation_2<K, Tds>;
using Alpha = CGAL::Alpha_shape_2<Dt>;
}  // namespace

std::vector<P2> convex_hull_2d(const std::vector<P2>& pts) {
  std::vector<K::Point_2> in, out;
  in.reserve(pts.size());
  for (auto& p : pts) in.emplace_back(p[0], p[1]);
  CGAL::convex_hull_2(in.begin(), in.end(), std::back_inserter(out));
  std::vector<P2> r;
  for (auto& p : out) r.push_back({p.x(), p.y()});
  return r;
}

namespace {
// The regularized alpha shape's boundary, each edge with the interior on its left.
std::vector<std::array<int, 2>> regular_edges(Dt& dt, double alpha2) {
  std::vector<std::array<int, 2>> edges;
  Alpha as(dt, alpha2, Alpha::REGULARIZED);
  for (auto e = as.alpha_shape_edges_begin(); e != as.alpha_shape_edges_end(); ++e) {
    if (as.classify(*e) != Alpha::REGULAR) continue;
    auto f = e->first;
    int i = e->second;
    // Orient each edge with the alpha-shape interior on its left (counter-clockwise loops).
    auto a = f->vertex(Dt::cw(i)), b = f->vertex(Dt::ccw(i));
    if (as.classify(f) != Alpha::INTERIOR) std::swap(a, b);
    edges.push_back({b->info(), a->info()});
  }
  return edges;
}

}  // namespace

std::vector<std::array<int, 2>> alpha_shape_edges(const std::vector<P2>& pts, double alpha2) {
  std::vector<std::pair<K::Point_2, int>> in;
  in.reserve(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) in.emplace_back(K::Point_2(pts[i][0], pts[i][1]), static_cast<int>(i));
  std::vector<std::array<int, 2>> edges;
  if (pts.size() < 3) return edges;
  Dt dt(in.begin(), in.end());
  if (dt.dimension() < 2) return edges;  // all points collinear: no area, no outline
  // Degenerate (lattice-aligned, nearly collinear) input can still trip CGAL's construction
  // checks in debug builds; an outline is optional, so treat that as "no outline".
  try {
    return regular_edges(dt, alpha2);
  } catch (const CGAL::Failure_exception&) {
    return {};
  }
}

std::vector<std::vector<int>> alpha_shape_index_loops(const std::vector<P2>& pts, double alpha2) {
  auto edges = alpha_shape_edges(pts, alpha2);
  std::multimap<int, int> next;
  for (auto& e : edges) next.emplace(e[0], e[1]);
  std::vector<std::vector<int>> loops;
  while (!next.empty()) {
    auto it = next.begin();
    const int start = it->first;
    int cur = it->second;
    next.erase(it);
    std::vector<int> loop = {start};
    while (cur != start) {
      loop.push_back(cur);
      auto n = next.find(cur);
      if (n == next.end()) break;  // open chain (degenerate); keep what we have
      const int nx = n->second;
      next.erase(n);
      cur = nx;
    }
    if (loop.size() >= 3) loops.push_back(std::move(loop));
  }
  auto area = [&](const std::vector<int>& l) {
    double a = 0;
    for (std::size_t i = 0, j = l.size() - 1; i < l.size(); j = i++) a += pts[l[j]][0] * pts[l[i]][1] - pts[l[i]][0] * pts[l[j]][1];
    return a / 2;
  };
  std::sort(loops.begin(), loops.end(), [&](auto& x, auto& y) { return area(x) > area(y); });
  return loops;
}

std::vector<std::vector<P2>> alpha_shape_loops(const std::vector<P2>& pts, double alpha2) {
  std::vector<std::vector<P2>> out;
  for (auto& l : alpha_shape_index_loops(pts, alpha2)) {
    std::vector<P2> q;
    for (int i : l) q.push_back(pts[i]);
    out.push_back(std::move(q));
  }
  return out;
}

}  // namespace roomtrace
