#pragma once
// 2D hulls of point sets (CGAL inside; this header stays light).
#include <array>
#include <vector>

namespace roomtrace {

using P2 = std::array<double, 2>;

// Convex hull, counter-clockwise.
std::vector<P2> convex_hull_2d(const std::vector<P2>& pts);

// Concave outline: the boundary of the 2D alpha shape (regularized) with squared radius
// alpha2, as closed loops (counter-clockwise outer boundaries first, longest first).
std::vector<std::vector<P2>> alpha_shape_loops(const std::vector<P2>& pts, double alpha2);

// The same loops as point indices into pts.
std::vector<std::vector<int>> alpha_shape_index_loops(const std::vector<P2>& pts, double alpha2);

// The boundary edges of the regularized alpha shape (point indices into pts).
std::vector<std::array<int, 2>> alpha_shape_edges(const std::vector<P2>& pts, double alpha2);

}  // namespace roomtrace
