#include "pipeline/room/plan_complex.hpp"

#include <CGAL/Arr_batched_point_location.h>
#include <CGAL/Arr_consolidated_curve_data_traits_2.h>
#include <CGAL/Arr_extended_dcel.h>
#include <CGAL/Arr_segment_traits_2.h>
#include <CGAL/Arrangement_2.h>
#include <CGAL/Exact_predicates_exact_constructions_kernel.h>

#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/boykov_kolmogorov_max_flow.hpp>
#include <limits>

namespace roomtrace::plan {
namespace {
using K = CGAL::Exact_predicates_exact_constructions_kernel;
using SegTraits = CGAL::Arr_segment_traits_2<K>;
// Consolidated data: an edge where two candidates' segments overlap knows both.
using Traits = CGAL::Arr_consolidated_curve_data_traits_2<SegTraits, int>;
using Dcel = CGAL::Arr_extended_dcel<Traits, int, int, int>;
using Arr = CGAL::Arrangement_2<Traits, Dcel>;
using Point = Traits::Point_2;

double ring_area(Arr::Ccb_halfedge_const_circulator c) {
  double a2 = 0;
  auto h = c;
  do {
    const auto &p = h->source()->point(), &q = h->target()->point();
    a2 += CGAL::to_double(p.x()) * CGAL::to_double(q.y()) - CGAL::to_double(q.x()) * CGAL::to_double(p.y());
  } while (++h != c);
  return a2 / 2;
}
}  // namespace

Complex build_complex(const std::vector<Segment>& segments, const Grid& grid) {
  Arr arr;
  std::vector<Traits::Curve_2> curves;
  curves.reserve(segments.size());
  for (const auto& s : segments) {
    if (std::hypot(s.b[0] - s.a[0], s.b[1] - s.a[1]) < 1e-6) continue;
    curves.emplace_back(SegTraits::Curve_2(Point(s.a[0], s.a[1]), Point(s.b[0], s.b[1])), s.candidate);
  }
  CGAL::insert(arr, curves.begin(), curves.end());

  Complex c;
  int vi = 0;
  for (auto v = arr.vertices_begin(); v != arr.vertices_end(); ++v) {
    v->set_data(vi++);
    c.vertices.push_back({CGAL::to_double(v->point().x()), CGAL::to_double(v->point().y())});
  }
  int fi = 0;
  for (auto f = arr.faces_begin(); f != arr.faces_end(); ++f) {
    if (f->is_unbounded()) {
      f->set_data(-1);
      continue;
    }
    f->set_data(fi++);
    double a = std::fabs(ring_area(f->outer_ccb()));
    for (auto h = f->inner_ccbs_begin(); h != f->inner_ccbs_end(); ++h) a -= std::fabs(ring_area(*h));
    c.face_area.push_back(std::max(0.0, a));
  }
  for (auto e = arr.edges_begin(); e != arr.edges_end(); ++e) {
    Edge out;
    out.v0 = e->source()->data(), out.v1 = e->target()->data();
    // The halfedge's face lies to its left.
    out.left = e->face()->data(), out.right = e->twin()->face()->data();
    for (auto d = e->curve().data().begin(); d != e->curve().data().end(); ++d) out.candidates.push_back(*d);
    c.edges.push_back(std::move(out));
  }

  c.cell_face.assign(grid.size(), -1);
  if (grid.size()) {
    std::vector<Point> pts;
    pts.reserve(grid.size());
    for (std::size_t k = 0; k < grid.size(); ++k) {
      const P2 p = grid.centre(k);
      pts.emplace_back(p[0], p[1]);
    }
    using Result = CGAL::Arr_point_location_result<Arr>::Type;
    std::vector<std::pair<Point, Result>> res;
    res.reserve(pts.size());
    CGAL::locate(arr, pts.begin(), pts.end(), std::back_inserter(res));
    for (auto& [p, r] : res) {
      const auto* f = boost::get<Arr::Face_const_handle>(&r);
      if (!f) continue;
      const long k = grid.index(CGAL::to_double(p.x()), CGAL::to_double(p.y()));
      if (k >= 0) c.cell_face[static_cast<std::size_t>(k)] = (*f)->data();
    }
  }
  return c;
}

std::vector<bool> cut_inside(const Complex& c, const std::vector<double>& cost_in, const std::vector<double>& cost_out,
                             const std::vector<double>& edge_cost, const std::vector<bool>& forced_in) {
  using namespace boost;
  using Tr = adjacency_list_traits<vecS, vecS, directedS>;
  using Graph = adjacency_list<vecS, vecS, directedS,
                               // vecS: the vertex index is built in (an interior vertex_index_t would be all zeros).
                               property<vertex_color_t, default_color_type, property<vertex_distance_t, long, property<vertex_predecessor_t, Tr::edge_descriptor>>>,
                               property<edge_capacity_t, double, property<edge_residual_capacity_t, double, property<edge_reverse_t, Tr::edge_descriptor>>>>;
  const int nf = static_cast<int>(c.face_area.size());
  Graph g(static_cast<std::size_t>(nf + 2));
  const int S = nf, T = nf + 1;  // source side: inside
  auto cap = get(edge_capacity, g);
  auto rev = get(edge_reverse, g);
  auto link = [&](int a, int b, double ab, double ba) {
    auto e1 = add_edge(a, b, g).first, e2 = add_edge(b, a, g).first;
    cap[e1] = ab, cap[e2] = ba, rev[e1] = e2, rev[e2] = e1;
  };
  const double inf = 1e12;
  for (int f = 0; f < nf; ++f) {
    // Cut S→f when f ends outside: pays cost_out; cut f→T when inside: pays cost_in.
    link(S, f, forced_in[static_cast<std::size_t>(f)] ? inf : cost_out[static_cast<std::size_t>(f)], 0);
    link(f, T, cost_in[static_cast<std::size_t>(f)], 0);
  }
  std::vector<double> to_outside(static_cast<std::size_t>(nf), 0.0);
  for (std::size_t k = 0; k < c.edges.size(); ++k) {
    const Edge& e = c.edges[k];
    if (e.left == e.right) continue;
    const double w = edge_cost[k];
    if (e.left < 0 || e.right < 0) to_outside[static_cast<std::size_t>(e.left < 0 ? e.right : e.left)] += w;
    else link(e.left, e.right, w, w);
  }
  for (int f = 0; f < nf; ++f)
    if (to_outside[static_cast<std::size_t>(f)] > 0) link(f, T, to_outside[static_cast<std::size_t>(f)], 0);
  boykov_kolmogorov_max_flow(g, S, T);
  // The source side of the minimum cut: what the source reaches through unsaturated edges.
  // (BK's colour map leaves nodes it never needed to visit gray, so it is not the cut.)
  auto res = get(edge_residual_capacity, g);
  std::vector<bool> in(static_cast<std::size_t>(nf + 2), false);
  std::vector<int> stack{S};
  in[static_cast<std::size_t>(S)] = true;
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    for (auto [e, end] = out_edges(v, g); e != end; ++e) {
      const int w = static_cast<int>(target(*e, g));
      if (!in[static_cast<std::size_t>(w)] && res[*e] > 1e-9) in[static_cast<std::size_t>(w)] = true, stack.push_back(w);
    }
  }
  in.resize(static_cast<std::size_t>(nf));
  return in;
}

}  // namespace roomtrace::plan
