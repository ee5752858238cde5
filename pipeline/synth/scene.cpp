#include "pipeline/synth/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace roomtrace::synth {

const char* label_name(int l) {
  static const char* n[] = {"floor", "ceiling", "wall", "window_frame", "door", "clutter", "outside"};
  return l >= 0 && l < 7 ? n[l] : "unknown";
}

Solid box(V3 lo, V3 hi, std::uint8_t label, std::int32_t instance) {
  Solid s;
  s.kind = Solid::box;
  s.centre = (lo + hi) * 0.5;
  s.half = (hi - lo) * 0.5;
  s.label = label;
  s.instance = instance;
  return s;
}

Solid oriented_box(V3 centre, V3 half, double yaw, std::uint8_t label, std::int32_t instance) {
  Solid s = box({0, 0, 0}, {0, 0, 0}, label, instance);
  s.centre = centre;
  s.half = half;
  s.yaw = yaw;
  return s;
}

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

std::array<double, 6> solid_bounds(const Solid& s) {
  V3 e;
  if (s.kind == Solid::box) {
    double c = std::fabs(std::cos(s.yaw)), n = std::fabs(std::sin(s.yaw));
    e = {c * s.half[0] + n * s.half[1], n * s.half[0] + c * s.half[1], s.half[2]};
  } else if (s.kind == Solid::cylinder) {
    e = {s.half[0], s.half[0], s.half[0]};
    e[s.axis] = s.half[1];
  } else {
    e = {s.half[0], s.half[0], s.half[0]};
  }
  return {s.centre[0] - e[0], s.centre[1] - e[1], s.centre[2] - e[2], s.centre[0] + e[0], s.centre[1] + e[1], s.centre[2] + e[2]};
}

// Slab test; returns the entry distance (> tmin) or +inf.
inline double slab(const double o[3], const double inv[3], const double lo[3], const double hi[3], double tmin, double tmax) {
  double t0 = tmin, t1 = tmax;
  for (int k = 0; k < 3; ++k) {
    double a = (lo[k] - o[k]) * inv[k], b = (hi[k] - o[k]) * inv[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return kInf;
  }
  return t0;
}

double hit_solid(const Solid& s, const V3& o, const V3& d, double tmin, double tmax) {
  if (s.kind == Solid::box) {
    V3 p = o - s.centre;
    double c = std::cos(-s.yaw), n = std::sin(-s.yaw);
    double lo[3] = {-s.half[0], -s.half[1], -s.half[2]}, hi[3] = {s.half[0], s.half[1], s.half[2]};
    double ol[3] = {c * p[0] - n * p[1], n * p[0] + c * p[1], p[2]};
    double dl[3] = {c * d[0] - n * d[1], n * d[0] + c * d[1], d[2]};
    double inv[3];
    for (int k = 0; k < 3; ++k) inv[k] = 1.0 / dl[k];
    // Entering only: a ray starting inside a solid does not hit it (the scanner is in air).
    double t = slab(ol, inv, lo, hi, -kInf, tmax);
    return t > tmin ? t : kInf;
  }
  if (s.kind == Solid::sphere) {
    V3 p = o - s.centre;
    double b = dot(p, d), c = dot(p, p) - s.half[0] * s.half[0];
    double disc = b * b - c;
    if (disc < 0) return kInf;
    double t = -b - std::sqrt(disc);
    return t > tmin && t < tmax ? t : kInf;
  }
  // Capped cylinder along an axis.
  const int a = s.axis, i = (a + 1) % 3, j = (a + 2) % 3;
  V3 p = o - s.centre;
  double best = kInf;
  const double r = s.half[0], h = s.half[1];
  double A = d[i] * d[i] + d[j] * d[j], B = p[i] * d[i] + p[j] * d[j], C = p[i] * p[i] + p[j] * p[j] - r * r;
  if (A > 1e-15) {
    double disc = B * B - A * C;
    if (disc >= 0) {
      double t = (-B - std::sqrt(disc)) / A;
      double z = p[a] + t * d[a];
      if (t > tmin && t < tmax && std::fabs(z) <= h) best = t;
    }
  }
  if (std::fabs(d[a]) > 1e-15)
    for (double cap : {-h, h}) {
      double t = (cap - p[a]) / d[a];
      if (t <= tmin || t >= tmax || t >= best) continue;
      double x = p[i] + t * d[i], y = p[j] + t * d[j];
      if (x * x + y * y <= r * r) best = t;
    }
  return best;
}
}  // namespace

void Scene::build() {
  bounds_.clear();
  for (const auto& s : solids) bounds_.push_back(solid_bounds(s));
  order_.resize(solids.size());
  for (std::size_t i = 0; i < order_.size(); ++i) order_[i] = static_cast<int>(i);
  nodes_.clear();
  if (!solids.empty()) build_node(0, static_cast<int>(solids.size()), 0);
}

int Scene::build_node(int first, int count, int depth) {
  Node n;
  for (int k = 0; k < 3; ++k) n.lo[k] = kInf, n.hi[k] = -kInf;
  for (int q = first; q < first + count; ++q)
    for (int k = 0; k < 3; ++k) {
      n.lo[k] = std::min(n.lo[k], bounds_[order_[q]][k]);
      n.hi[k] = std::max(n.hi[k], bounds_[order_[q]][k + 3]);
    }
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back(n);
  if (count <= 2 || depth > 40) {
    nodes_[id].first = first;
    nodes_[id].count = count;
    return id;
  }
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (n.hi[k] - n.lo[k] > n.hi[axis] - n.lo[axis]) axis = k;
  const int mid = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + first + count, [&](int a, int b) {
    return bounds_[a][axis] + bounds_[a][axis + 3] < bounds_[b][axis] + bounds_[b][axis + 3];
  });
  int l = build_node(first, mid - first, depth + 1);
  int r = build_node(mid, first + count - mid, depth + 1);
  nodes_[id].left = l;
  nodes_[id].right = r;
  return id;
}

Hit Scene::cast(const V3& o, const V3& d, double tmin, double tmax) const {
  Hit best;
  best.t = tmax;
  if (nodes_.empty()) return {tmax, -1};
  const double oo[3] = {o[0], o[1], o[2]};
  const double inv[3] = {1.0 / d[0], 1.0 / d[1], 1.0 / d[2]};
  int stack[96];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const Node& n = nodes_[stack[--sp]];
    if (slab(oo, inv, n.lo, n.hi, tmin, best.t) == kInf) continue;
    if (n.left < 0) {
      for (int q = n.first; q < n.first + n.count; ++q) {
        double t = hit_solid(solids[order_[q]], o, d, tmin, best.t);
        if (t < best.t) best.t = t, best.solid = order_[q];
      }
    } else {
      stack[sp++] = n.left;
      stack[sp++] = n.right;
    }
  }
  return best;
}

}  // namespace roomtrace::synth
