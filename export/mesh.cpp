#include "export/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace roomtrace::exporter {
using nlohmann::json;

namespace {

P3 sub(const P3& a, const P3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
P3 add(const P3& a, const P3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
P3 mul(const P3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double dot(const P3& a, const P3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
P3 cross(const P3& a, const P3& b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
P3 unit(const P3& a) {
  const double n = std::sqrt(dot(a, a));
  return n > 0 ? mul(a, 1 / n) : a;
}
P3 p3(const json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

// Adds a quad a-b-c-d (counter-clockwise seen from n) as two triangles.
void quad(Mesh& m, const P3& a, const P3& b, const P3& c, const P3& d, const P3& n) {
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  for (const P3* p : {&a, &b, &c, &d}) m.positions.push_back(*p), m.normals.push_back(n);
  // Orient by the actual winding so the front face is the normal side.
  const bool ccw = dot(cross(sub(b, a), sub(c, a)), n) >= 0;
  if (ccw) m.indices.insert(m.indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
  else m.indices.insert(m.indices.end(), {base, base + 2, base + 1, base, base + 3, base + 2});
}

}  // namespace

Mesh wall_mesh(const json& s) {
  Mesh m;
  m.id = s["id"], m.kind = "wall";
  const P3 n = unit(p3(s["plane"]["normal"]));
  const P3 af = p3(s["corners"][0]), ac = p3(s["corners"][1]), bc = p3(s["corners"][2]), bf = p3(s["corners"][3]);
  const P3 ax = unit(sub(bf, af));
  const P3 ay = unit(cross(ax, n));  // up the wall, in its plane (n into the room, ax along it)
  const double L = dot(sub(bf, af), ax);
  auto uv = [&](const P3& p) { return std::array<double, 2>{dot(sub(p, af), ax), dot(sub(p, af), ay)}; };
  const double b0 = uv(af)[1], b1 = uv(bf)[1], t0 = uv(ac)[1], t1 = uv(bc)[1];
  auto bottom = [&](double u) { return b0 + (b1 - b0) * u / L; };
  auto top = [&](double u) { return t0 + (t1 - t0) * u / L; };
  struct R {
    double u0, u1, v0, v1;
  };
  std::vector<R> holes;
  std::vector<double> us = {0, L}, vs;
  for (const auto& o : s.value("openings", json::array())) {
    R r{1e300, -1e300, 1e300, -1e300};
    for (const auto& c : o["corners"]) {
      const auto q = uv(p3(c));
      r.u0 = std::min(r.u0, q[0]), r.u1 = std::max(r.u1, q[0]), r.v0 = std::min(r.v0, q[1]), r.v1 = std::max(r.v1, q[1]);
    }
    r.u0 = std::clamp(r.u0, 0.0, L), r.u1 = std::clamp(r.u1, 0.0, L);
    holes.push_back(r);
    us.push_back(r.u0), us.push_back(r.u1), vs.push_back(r.v0), vs.push_back(r.v1);
  }
  std::sort(us.begin(), us.end());
  us.erase(std::unique(us.begin(), us.end(), [](double a, double b) { return std::fabs(a - b) < 1e-6; }), us.end());
  // Rows: from the floor edge to the ceiling edge with the openings' sills and heads between.
  const double vmin = std::min(b0, b1), vmax = std::max(t0, t1);
  std::vector<double> rows = {vmin, vmax};
  for (double v : vs)
    if (v > vmin + 1e-6 && v < vmax - 1e-6) rows.push_back(v);
  std::sort(rows.begin(), rows.end());
  rows.erase(std::unique(rows.begin(), rows.end(), [](double a, double b) { return std::fabs(a - b) < 1e-6; }), rows.end());
  auto at = [&](double u, double v, bool is_bottom, bool is_top) {
    const double vv = is_bottom ? std::max(v, bottom(u)) : is_top ? std::min(v, top(u)) : std::clamp(v, bottom(u), top(u));
    return add(af, add(mul(ax, u), mul(ay, vv)));
  };
  for (std::size_t i = 0; i + 1 < us.size(); ++i)
    for (std::size_t j = 0; j + 1 < rows.size(); ++j) {
      const double u0 = us[i], u1 = us[i + 1], v0 = rows[j], v1 = rows[j + 1];
      if (u1 - u0 < 1e-6) continue;
      const double cu = (u0 + u1) / 2, cv = (v0 + v1) / 2;
      bool hole = false;
      for (auto& h : holes) hole |= cu > h.u0 && cu < h.u1 && cv > h.v0 && cv < h.v1;
      if (hole) continue;
      const bool bot = j == 0, tp = j + 2 == rows.size();
      quad(m, at(u0, v0, bot, false), at(u1, v0, bot, false), at(u1, v1, false, tp), at(u0, v1, false, tp), n);
    }
  m.extras = {{"id", m.id}, {"kind", "wall"}, {"length", L}, {"height", std::max(t0, t1) - std::min(b0, b1)},
              {"openings", s.value("openings", json::array()).size()}};
  return m;
}

Mesh polygon_mesh(const json& s) {
  Mesh m;
  m.id = s["id"], m.kind = s["kind"];
  const P3 n = unit(p3(s["plane"]["normal"]));
  std::vector<P3> pts;
  for (const auto& c : s["corners"]) pts.push_back(p3(c));
  if (pts.size() < 3) throw std::runtime_error("surface " + m.id + ": fewer than 3 corners");
  // 2D frame in the plane; ear clipping on a polygon made counter-clockwise about n.
  const P3 ax = unit(sub(pts[1], pts[0])), ay = cross(n, ax);
  std::vector<std::array<double, 2>> q;
  for (auto& p : pts) q.push_back({dot(sub(p, pts[0]), ax), dot(sub(p, pts[0]), ay)});
  double area2 = 0;
  for (std::size_t i = 0, j = q.size() - 1; i < q.size(); j = i++) area2 += q[j][0] * q[i][1] - q[i][0] * q[j][1];
  std::vector<std::uint32_t> idx(q.size());
  for (std::uint32_t i = 0; i < idx.size(); ++i) idx[i] = i;
  if (area2 < 0) std::reverse(idx.begin(), idx.end());
  for (auto& p : pts) m.positions.push_back(p), m.normals.push_back(n);
  auto cr = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    return (q[b][0] - q[a][0]) * (q[c][1] - q[a][1]) - (q[b][1] - q[a][1]) * (q[c][0] - q[a][0]);
  };
  auto inside = [&](std::uint32_t p, std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    return cr(a, b, p) > 1e-12 && cr(b, c, p) > 1e-12 && cr(c, a, p) > 1e-12;
  };
  for (int guard = 0; idx.size() > 3 && guard < 100000; ++guard) {
    bool clipped = false;
    for (std::size_t i = 0; i < idx.size(); ++i) {
      const std::uint32_t a = idx[(i + idx.size() - 1) % idx.size()], b = idx[i], c = idx[(i + 1) % idx.size()];
      if (cr(a, b, c) <= 1e-12) continue;  // reflex or degenerate
      bool ear = true;
      for (auto p : idx)
        if (p != a && p != b && p != c && inside(p, a, b, c)) ear = false;
      if (!ear) continue;
      m.indices.insert(m.indices.end(), {a, b, c});
      idx.erase(idx.begin() + static_cast<std::ptrdiff_t>(i));
      clipped = true;
      break;
    }
    if (!clipped) break;  // degenerate remainder: fan it
  }
  for (std::size_t i = 1; i + 1 < idx.size(); ++i) m.indices.insert(m.indices.end(), {idx[0], idx[i], idx[i + 1]});
  double area = 0;
  for (std::size_t t = 0; t < m.indices.size(); t += 3)
    area += std::fabs(cr(m.indices[t], m.indices[t + 1], m.indices[t + 2])) / 2;
  m.extras = {{"id", m.id}, {"kind", m.kind}, {"area", area}};
  return m;
}

Mesh opening_mesh(const json& o, const P3& wall_normal, double inset) {
  Mesh m;
  m.id = o["id"], m.kind = o["kind"];
  const P3 n = unit(wall_normal), back = mul(n, -inset);
  std::vector<P3> c;
  for (const auto& p : o["corners"]) c.push_back(add(p3(p), back));
  quad(m, c[0], c[3], c[2], c[1], n);
  m.extras = {{"id", m.id}, {"kind", m.kind}, {"width", o["width"]}, {"height", o["height"]}, {"sill", o["sill"]},
              {"confidence", o.value("confidence", 1.0)}};
  if (o.contains("connection")) m.extras["connection"] = o["connection"];
  return m;
}

std::vector<Mesh> room_meshes(const json& model) {
  std::vector<Mesh> out;
  for (const auto& r : model["rooms"])
    for (const auto& s : r["surfaces"]) {
      out.push_back(s["kind"] == "wall" ? wall_mesh(s) : polygon_mesh(s));
      out.back().extras["room"] = r["id"];
      for (const auto& o : s.value("openings", json::array())) {
        out.push_back(opening_mesh(o, p3(s["plane"]["normal"]), o["kind"] == "door" ? 0.04 : 0.08));
        out.back().extras["wall"] = s["id"];
        out.back().extras["room"] = r["id"];
      }
    }
  return out;
}

}  // namespace roomtrace::exporter
