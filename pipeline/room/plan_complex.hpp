#pragma once
// The storey's plan as a cell complex (CGAL Arrangement_2 of the wall candidates' segments)
// and the two graph cuts over it (Boost.Graph Boykov-Kolmogorov). CGAL and Boost.Graph stay
// in plan_complex.cpp; this header is plain data.
#include <array>
#include <cmath>
#include <vector>

#include "pipeline/geometry2d/hull2d.hpp"

namespace roomtrace::plan {

struct Segment {
  P2 a, b;
  int candidate = -1;  // the wall candidate it lies on
};

// Axis-aligned grid of square cells over the plan; cell (i, j) has its centre at
// (x0 + (i + ½) cell, y0 + (j + ½) cell), index j * nx + i.
struct Grid {
  double x0 = 0, y0 = 0, cell = 0.1;
  int nx = 0, ny = 0;
  std::size_t size() const { return static_cast<std::size_t>(nx) * ny; }
  P2 centre(std::size_t k) const {
    return {x0 + (static_cast<double>(k % nx) + 0.5) * cell, y0 + (static_cast<double>(k / nx) + 0.5) * cell};
  }
  long index(double x, double y) const {
    const long i = static_cast<long>(std::floor((x - x0) / cell)), j = static_cast<long>(std::floor((y - y0) / cell));
    return (i < 0 || j < 0 || i >= nx || j >= ny) ? -1 : j * nx + i;
  }
};

struct Edge {
  int v0 = -1, v1 = -1;          // vertices; the edge runs v0 → v1
  int left = -1, right = -1;     // faces on each side (-1: the unbounded face)
  std::vector<int> candidates;   // wall candidates the edge lies on (overlapping segments give several)
};

struct Complex {
  std::vector<P2> vertices;
  std::vector<Edge> edges;
  std::vector<double> face_area;     // m², bounded faces (exact outer boundary minus holes)
  std::vector<int> cell_face;        // grid cell → face (-1: unbounded or on an edge)
};

// Inserts the segments (overlaps and crossings split them) and locates every grid cell centre.
Complex build_complex(const std::vector<Segment>& segments, const Grid& grid);

// Two-label cut: face costs (cost_in[f]: cost of calling f inside, cost_out[f]: outside),
// pairwise costs per edge (paid when its two faces differ; an edge on the unbounded face
// pays when its face is inside). Faces with forced_in are inside. Returns inside per face.
std::vector<bool> cut_inside(const Complex& c, const std::vector<double>& cost_in, const std::vector<double>& cost_out,
                             const std::vector<double>& edge_cost, const std::vector<bool>& forced_in);

}  // namespace roomtrace::plan
