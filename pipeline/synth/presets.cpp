// The generated interiors. Every preset jitters sizes and positions by the seed.
#include <cmath>
#include <stdexcept>

#include "pipeline/synth/spec.hpp"

namespace roomtrace::synth {
namespace {

int next_instance = 1000;

struct Jitter {
  std::mt19937_64& rng;
  double operator()(double v, double amp) {
    return v + std::uniform_real_distribution<double>(-amp, amp)(rng);
  }
  bool coin(double p) { return std::uniform_real_distribution<double>(0, 1)(rng) < p; }
};

RoomSpec box_room(const std::string& id, double x0, double y0, double W, double D, double H, double t) {
  RoomSpec r;
  r.id = id;
  r.polygon = {{x0, y0}, {x0 + W, y0}, {x0 + W, y0 + D}, {x0, y0 + D}};
  r.ceiling_z = H;
  r.thickness.assign(4, t);
  r.openings.assign(4, {});
  return r;
}

OpeningSpec window(double u0, double w, double sill, double h) {
  OpeningSpec o;
  o.kind = "window", o.u0 = u0, o.width = w, o.sill = sill, o.height = h;
  return o;
}
OpeningSpec door(double u0, double w, double h, bool open) {
  OpeningSpec o;
  o.kind = "door", o.u0 = u0, o.width = w, o.sill = 0, o.height = h, o.open = open;
  return o;
}

// Clutter pieces (label clutter, one instance each).
void table(std::vector<Solid>& s, double cx, double cy, double w, double d, double h, double yaw = 0) {
  int inst = next_instance++;
  double c = std::cos(yaw), n = std::sin(yaw);
  s.push_back(oriented_box({cx, cy, h - 0.02}, {w / 2, d / 2, 0.02}, yaw, clutter, inst));
  for (int i = 0; i < 4; ++i) {
    double lx = (i & 1 ? 1 : -1) * (w / 2 - 0.05), ly = (i & 2 ? 1 : -1) * (d / 2 - 0.05);
    s.push_back(oriented_box({cx + c * lx - n * ly, cy + n * lx + c * ly, (h - 0.04) / 2}, {0.025, 0.025, (h - 0.04) / 2}, yaw, clutter, inst));
  }
}
void chair(std::vector<Solid>& s, double cx, double cy, double yaw) {
  int inst = next_instance++;
  double c = std::cos(yaw), n = std::sin(yaw);
  s.push_back(oriented_box({cx, cy, 0.45}, {0.22, 0.22, 0.02}, yaw, clutter, inst));
  s.push_back(oriented_box({cx - c * 0.22, cy - n * 0.22, 0.7}, {0.02, 0.22, 0.25}, yaw, clutter, inst));
  s.push_back(box({cx - 0.02, cy - 0.02, 0}, {cx + 0.02, cy + 0.02, 0.43}, clutter, inst));
}
// A cabinet or shelf standing against the inner face of a wall from a to b.
void against_wall(std::vector<Solid>& s, V2 a, V2 b, double u0, double len, double depth, double h, bool shelf,
                  double gap = 0.02, double fill = 1.0) {
  int inst = next_instance++;
  double L = std::hypot(b.x - a.x, b.y - a.y);
  V2 d{(b.x - a.x) / L, (b.y - a.y) / L}, n{-d.y, d.x};
  double yaw = std::atan2(d.y, d.x);
  auto at = [&](double u, double w, double z) { return V3{a.x + d.x * u + n.x * w, a.y + d.y * u + n.y * w, z}; };
  if (!shelf) {
    s.push_back(oriented_box(at(u0 + len / 2, gap + depth / 2, h / 2), {len / 2, depth / 2, h / 2}, yaw, clutter, inst));
    return;
  }
  for (double su : {u0 + 0.01, u0 + len - 0.01})
    s.push_back(oriented_box(at(su, gap + depth / 2, h / 2), {0.01, depth / 2, h / 2}, yaw, clutter, inst));
  for (double z = 0.05; z < h; z += 0.4)
    s.push_back(oriented_box(at(u0 + len / 2, gap + depth / 2, z), {len / 2, depth / 2, 0.012}, yaw, clutter, inst));
  // Stored boxes on the boards hide most of the wall behind them.
  int slot = 0;
  for (double z = 0.062; z + 0.3 < h; z += 0.4)
    for (double u = u0 + 0.1; u + 0.3 < u0 + len; u += 0.45)
      if (std::fmod(++slot * 0.618034, 1.0) < fill)  // a golden-ratio sequence fills about `fill` of the slots
        s.push_back(oriented_box(at(u + 0.15, gap + depth / 2, z + 0.15), {0.17, depth / 2 - 0.02, 0.15}, yaw, clutter, inst));
}
void whiteboard(std::vector<Solid>& s, V2 a, V2 b, double u0, double len, double z0, double h) {
  double L = std::hypot(b.x - a.x, b.y - a.y);
  V2 d{(b.x - a.x) / L, (b.y - a.y) / L}, n{-d.y, d.x};
  double u = u0 + len / 2;
  s.push_back(oriented_box({a.x + d.x * u + n.x * 0.01, a.y + d.y * u + n.y * 0.01, z0 + h / 2}, {len / 2, 0.01, h / 2},
                           std::atan2(d.y, d.x), clutter, next_instance++));
}
// A pipe along an axis-aligned wall, under the ceiling.
Solid pipe(int axis, V3 centre, double radius, double half_len) {
  Solid p;
  p.kind = Solid::cylinder;
  p.axis = axis;
  p.centre = centre;
  p.half = {radius, half_len, 0};
  p.label = clutter;
  p.instance = next_instance++;
  return p;
}

// Facades across the street, the ground and trees, around the bounding box of the rooms.
void outside_world(std::vector<Solid>& s, Jitter& j, double x0, double y0, double x1, double y1, double ground_z) {
  s.push_back(box({x0 - 60, y0 - 60, ground_z - 1}, {x1 + 60, y1 + 60, ground_z}, outside, next_instance++));
  const double gap = j(14, 2);
  s.push_back(box({x0 - 30, y0 - gap - 2, ground_z}, {x1 + 30, y0 - gap, ground_z + 14}, outside, next_instance++));
  s.push_back(box({x0 - 30, y1 + gap, ground_z}, {x1 + 30, y1 + gap + 2, ground_z + 14}, outside, next_instance++));
  s.push_back(box({x0 - gap - 2, y0 - 30, ground_z}, {x0 - gap, y1 + 30, ground_z + 14}, outside, next_instance++));
  s.push_back(box({x1 + gap, y0 - 30, ground_z}, {x1 + gap + 2, y1 + 30, ground_z + 14}, outside, next_instance++));
  for (int k = 0; k < 6; ++k) {
    double tx = j((x0 + x1) / 2, (x1 - x0) / 2 + 2), ty = k % 2 ? y0 - j(6, 1.5) : y1 + j(6, 1.5);
    Solid trunk = pipe(2, {tx, ty, ground_z + 1.5}, 0.15, 1.5);
    trunk.label = outside;
    s.push_back(trunk);
    Solid crown;
    crown.kind = Solid::sphere;
    crown.centre = {tx, ty, ground_z + 4.2};
    crown.half = {j(1.8, 0.5), 0, 0};
    crown.label = outside;
    crown.instance = trunk.instance;
    s.push_back(crown);
  }
}

V3 scanner(Jitter& j, double x, double y) { return {j(x, 0.3), j(y, 0.3), j(1.45, 0.1)}; }

SceneSpec office(Jitter& j) {
  SceneSpec s;
  const double W = j(6.0, 0.4), D = j(4.5, 0.3), H = j(2.8, 0.1), t = 0.25;
  RoomSpec r = box_room("R1", 0, 0, W, D, H, t);
  r.openings[0] = {window(j(0.9, 0.2), 1.3, j(0.9, 0.05), 1.3), window(j(W - 2.3, 0.2), 1.3, j(0.9, 0.05), 1.3)};
  r.openings[0][j.coin(0.5) ? 0 : 1].mullion = true;
  r.openings[2] = {door(j(W - 1.8, 0.2), 0.9, 2.05, j.coin(0.5))};
  auto& p = r.polygon;
  table(s.extra, W * 0.35, D * 0.45, 1.6, 0.8, 0.74);
  chair(s.extra, W * 0.35, D * 0.45 - 0.6, M_PI / 2);
  table(s.extra, W * 0.7, D * 0.5, 1.4, 0.7, 0.74, 0.1);
  chair(s.extra, W * 0.7 + 0.1, D * 0.5 + 0.6, -M_PI / 2);
  against_wall(s.extra, p[1], p[2], j(0.6, 0.2), 1.2, 0.45, 1.9, false);  // east wall cabinets
  against_wall(s.extra, p[3], p[0], j(1.0, 0.3), 1.6, 0.35, 2.0, true);   // west wall shelf
  r.openings[2][0].u0 = j(0.4, 0.1);                                     // north wall: door near its start,
  whiteboard(s.extra, p[2], p[3], j(1.9, 0.1), 1.8, 0.9, 1.1);           // then the whiteboard
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, W * 0.5, D * 0.3));
  return s;
}

SceneSpec seminar(Jitter& j) {
  SceneSpec s;
  const double W = j(9.0, 0.5), D = j(6.5, 0.3), H = j(3.0, 0.1), t = 0.3;
  RoomSpec r = box_room("R1", 0, 0, W, D, H, t);
  const double ww = 1.6, gap = (W - 3 * ww) / 4;
  for (int k = 0; k < 3; ++k) r.openings[0].push_back(window(gap + k * (ww + gap) + j(0, 0.15), ww, j(0.85, 0.05), 1.5));
  r.openings[3] = {door(j(D - 1.6, 0.2), 1.0, 2.1, true)};
  table(s.extra, W * 0.5, D * 0.7, 2.4, 0.9, 0.74);
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, W * 0.45, D * 0.45));
  return s;
}

SceneSpec basement(Jitter& j, int nscans) {
  SceneSpec s;
  const double W = j(7.0, 0.3), D = j(5.0, 0.3), H = j(2.5, 0.05), t = 0.3;
  RoomSpec r = box_room("R1", 0, 0, W, D, H, t);
  const double wu = j(W * 0.55, 0.2);
  r.openings[0] = {window(wu, 1.0, 1.45, 0.6)};
  r.openings[0][0].fan = j.coin(0.5);
  r.openings[3] = {door(j(1.0, 0.2), 0.9, 2.0, j.coin(0.5))};
  auto& p = r.polygon;
  // A vertical pipe in front of the window, pipes along two walls under the ceiling.
  s.extra.push_back(pipe(2, {wu + 0.5 + j(0, 0.1), 0.12, H / 2}, 0.06, H / 2));
  s.extra.push_back(pipe(0, {W / 2, 0.25, H - 0.2}, 0.08, W / 2));
  s.extra.push_back(pipe(0, {W / 2, 0.45, H - 0.15}, 0.05, W / 2));
  s.extra.push_back(pipe(1, {W - 0.3, D / 2, H - 0.25}, 0.1, D / 2));
  // Shelves along about half of the north wall, standing off it (seen behind from aside);
  // a boiler-like cabinet; a column.
  against_wall(s.extra, p[2], p[3], j(0.5, 0.2), W * 0.5, 0.45, 2.1, true, 0.25, 0.6);
  against_wall(s.extra, p[1], p[2], j(1.2, 0.2), 1.0, 0.7, 1.8, false);
  s.extra.push_back(box({W * 0.3, D * 0.55, 0}, {W * 0.3 + 0.35, D * 0.55 + 0.35, H}, clutter, next_instance++));
  s.rooms.push_back(r);
  if (nscans == 1) {
    s.scans.push_back(scanner(j, W * 0.55, D * 0.4));
  } else {
    for (auto [fx, fy] : {std::pair{0.25, 0.3}, {0.75, 0.3}, {0.75, 0.72}, {0.25, 0.72}}) s.scans.push_back(scanner(j, W * fx, D * fy));
  }
  return s;
}

SceneSpec lshape(Jitter& j) {
  SceneSpec s;
  const double A = j(8.0, 0.4), B = j(4.0, 0.2), C = j(4.0, 0.2), E = j(7.0, 0.3), H = j(2.7, 0.1), t = 0.25;
  RoomSpec r;
  r.id = "R1";
  r.polygon = {{0, 0}, {A, 0}, {A, B}, {C, B}, {C, E}, {0, E}};
  r.ceiling_z = H;
  r.thickness.assign(6, t);
  r.openings.assign(6, {});
  r.openings[0] = {window(j(1.5, 0.3), 1.2, 0.9, 1.3)};
  r.openings[1] = {window(j(1.2, 0.3), 1.2, 0.9, 1.3)};
  r.openings[4] = {door(j(1.2, 0.3), 0.9, 2.05, true)};
  table(s.extra, A * 0.75, B * 0.5, 1.2, 0.8, 0.74);
  against_wall(s.extra, r.polygon[5], r.polygon[0], j(1.5, 0.3), 1.2, 0.4, 1.8, false);
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, C * 0.5, B * 0.5));
  return s;
}

SceneSpec skewed(Jitter& j) {
  SceneSpec s;
  const double W = j(6.0, 0.3), D = j(4.5, 0.2), H = j(2.8, 0.1), t = 0.25, dx = j(0.8, 0.2);  // east wall ~80°
  RoomSpec r;
  r.id = "R1";
  r.polygon = {{0, 0}, {W, 0}, {W + dx, D}, {0, D}};
  r.ceiling_z = H;
  r.thickness.assign(4, t);
  r.openings.assign(4, {});
  r.openings[1] = {window(j(1.4, 0.3), 1.4, 0.9, 1.3)};
  r.openings[3] = {door(j(1.4, 0.3), 0.9, 2.05, false)};
  table(s.extra, W * 0.4, D * 0.5, 1.4, 0.8, 0.74);
  chair(s.extra, W * 0.4, D * 0.5 + 0.6, -M_PI / 2);
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, W * 0.55, D * 0.45));
  return s;
}

SceneSpec large(Jitter& j) {
  SceneSpec s;
  const double W = 24, D = 14, H = 4, t = 0.3;
  RoomSpec r = box_room("R1", 0, 0, W, D, H, t);
  for (int k = 0; k < 6; ++k) r.openings[0].push_back(window(1.5 + k * 3.8 + j(0, 0.2), 2.0, 1.0, 2.0));
  r.openings[2] = {door(2.0, 1.2, 2.2, true), door(W - 4.0, 1.2, 2.2, false)};
  for (int k = 0; k < 8; ++k) table(s.extra, 3 + k * 2.5, D * 0.5 + j(0, 1.5), 1.6, 0.8, 0.74, j(0, 0.3));
  for (int k = 0; k < 4; ++k) s.extra.push_back(box({4.0 + k * 5.3, 9.5, 0}, {4.4 + k * 5.3, 9.9, H}, clutter, next_instance++));
  against_wall(s.extra, r.polygon[1], r.polygon[2], 2.0, 6.0, 0.5, 2.2, true);
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, W * 0.3, D * 0.4));
  s.scans.push_back(scanner(j, W * 0.7, D * 0.6));
  return s;
}

// Several box rooms in a row, joined by doors in the shared walls (half thickness each side).
SceneSpec floor_plan(Jitter& j, int n) {
  SceneSpec s;
  const double D = j(5.0, 0.3), H = j(2.8, 0.05), t = 0.24;
  double x = 0;
  for (int i = 0; i < n; ++i) {
    const double W = j(4.5, 0.5);
    RoomSpec r = box_room("R" + std::to_string(i + 1), x, 0, W, D, H, t);
    if (i > 0) r.thickness[3] = t / 2;
    if (i + 1 < n) r.thickness[1] = t / 2;
    r.openings[0] = {window(j(W / 2 - 0.6, 0.3), 1.2, 0.9, 1.3)};
    table(s.extra, x + W * 0.5, D * 0.6, 1.2, 0.7, 0.74);
    s.rooms.push_back(r);
    s.scans.push_back(scanner(j, x + W * 0.5, D * 0.35));
    x += W + t;
  }
  // Doors in the shared walls: the same hole seen from both sides (u runs the other way).
  for (int i = 0; i + 1 < n; ++i) {
    const double u = j(D - 1.8, 0.3);
    OpeningSpec a = door(u, 0.9, 2.05, true), b = door(D - u - 0.9, 0.9, 2.05, true);
    a.corridor = b.corridor = false;
    s.rooms[i].openings[1].push_back(a);
    s.rooms[i + 1].openings[3].push_back(b);
  }
  return s;
}

// Offices on both sides of a corridor (n per side): outer walls 25 cm, inner 12 cm (6 cm
// each side of a shared wall), one scan per office and two in the corridor, open doors with
// their leaf in the office, a window per office, the corridor's far end a door to outside.
SceneSpec corridor(Jitter& j, int n) {
  SceneSpec s;
  const double D = j(4.6, 0.3), C = j(2.0, 0.2), H = j(2.8, 0.05), to = 0.25, ti = 0.12, h = ti / 2;
  std::vector<double> ws, wn;
  double X = 0;
  for (int i = 0; i < n; ++i) ws.push_back(j(4.0, 0.5)), X += ws.back();
  X += (n - 1) * ti;
  // North offices split the same length differently.
  double rest = X - (n - 1) * ti;
  for (int i = 0; i < n; ++i) wn.push_back(i + 1 < n ? j(rest / (n - i), 0.4) : rest), rest -= wn.back();
  const double yc0 = D + ti, yc1 = yc0 + C, yn0 = yc1 + ti;
  RoomSpec cor = box_room("R" + std::to_string(2 * n + 1), 0, yc0, X, C, H, h);
  cor.thickness[1] = cor.thickness[3] = to;
  cor.openings[1] = {door(j(C / 2 - 0.45, 0.2), 0.9, 2.05, true)};  // to outside (a corridor behind)
  auto office = [&](const std::string& id, double x, double y, double W, bool south) {
    RoomSpec r = box_room(id, x, y, W, D, H, h);
    const int outer = south ? 0 : 2, inner = south ? 2 : 0;
    r.thickness[outer] = to;
    r.thickness[1] = x + W + 1e-6 >= X ? to : h;
    r.thickness[3] = x <= 1e-6 ? to : h;
    r.thickness[inner] = h;
    r.openings[outer] = {window(j(W / 2 - 0.6, 0.3), 1.2, j(0.9, 0.05), 1.3)};
    // The door: the same hole in the office's and the corridor's wall (u runs the other way).
    const double u = j(0.5, 0.15), w = 0.9;
    OpeningSpec a = door(u, w, 2.05, true), b = door(0, w, 2.05, true);
    a.corridor = b.corridor = false;
    a.leaf = false;  // the corridor side's leaf swings into the office
    if (south) b.u0 = x + W - u - w, cor.openings[0].push_back(b);  // office edge 2 runs x+W → x; corridor edge 0 runs 0 → X
    else b.u0 = X - (x + u + w), cor.openings[2].push_back(b);      // office edge 0 runs x → x+W; corridor edge 2 runs X → 0
    r.openings[inner].push_back(a);
    const double cyd = south ? y + D * 0.35 : y + D * 0.65;
    table(s.extra, x + W * 0.55, cyd, 1.4, 0.7, 0.74, j(0, 0.1));
    chair(s.extra, x + W * 0.55, cyd + (south ? -0.6 : 0.6), south ? M_PI / 2 : -M_PI / 2);
    against_wall(s.extra, r.polygon[1], r.polygon[2], j(0.8, 0.2), 1.0, 0.45, 1.9, false);  // a cabinet on the east wall
    s.scans.push_back(scanner(j, x + W * 0.4, y + D * (south ? 0.6 : 0.4)));
    return r;
  };
  double x = 0;
  for (int i = 0; i < n; ++i) s.rooms.push_back(office("R" + std::to_string(i + 1), x, 0, ws[i], true)), x += ws[i] + ti;
  x = 0;
  for (int i = 0; i < n; ++i) s.rooms.push_back(office("R" + std::to_string(n + i + 1), x, yn0, wn[i], false)), x += wn[i] + ti;
  s.rooms.push_back(cor);
  s.scans.push_back(scanner(j, X * 0.25, yc0 + C / 2));
  s.scans.push_back(scanner(j, X * 0.75, yc0 + C / 2));
  return s;
}

// The benchmark storey, L-shaped: the corridor wing (n offices per side, a corridor with a
// suspended ceiling) and a wing of m walk-through rooms north of the east-most office, the
// last with a slanted (non-Manhattan) outer wall; ceilings differ per room; every room has
// a scan and the ground and facades are seen through the windows.
SceneSpec storey(Jitter& j, int n) {
  SceneSpec s = corridor(j, n);
  const double to = 0.25, ti = 0.12, h = ti / 2;
  RoomSpec& cor = s.rooms.back();
  cor.ceiling_z = j(2.6, 0.03);
  RoomSpec& east = s.rooms[2 * n - 1];  // north side, east-most: its outer wall becomes shared
  const double xb0 = east.polygon[0].x, xb1 = east.polygon[1].x, Wb = xb1 - xb0;
  double y = east.polygon[2].y + ti;
  east.thickness[2] = h;
  east.openings[2].clear();
  auto shared_door = [&](RoomSpec& below, RoomSpec& above) {  // below's edge 2 runs xb1 → xb0, above's edge 0 xb0 → xb1
    const double w = 0.9, u = j(Wb / 2 - 0.45, Wb / 2 - 0.8);
    OpeningSpec a = door(u, w, 2.05, true), b = door(Wb - u - w, w, 2.05, true);
    a.corridor = b.corridor = false;
    b.leaf = false;
    above.openings[0].push_back(a);
    below.openings[2].push_back(b);
  };
  const int m = 4;
  const double hs[] = {3.2, 2.8, 3.0, 2.7};
  std::size_t below = static_cast<std::size_t>(2 * n - 1);
  for (int k = 0; k < m; ++k) {
    const double L = j(4.2, 0.4);
    RoomSpec r = box_room("R" + std::to_string(2 * n + 2 + k), xb0, y, Wb, L, j(hs[k], 0.05), h);
    r.thickness[1] = r.thickness[3] = to;
    if (k + 1 == m) r.thickness[2] = to, r.polygon[2].y += j(1.0, 0.2);  // the slanted north wall (~14°)
    r.openings[1] = {window(j(L / 2 - 0.6, 0.3), 1.2, j(0.9, 0.05), 1.3)};
    if (k + 1 == m) r.openings[2] = {window(j(Wb / 2 - 0.6, 0.3), 1.2, j(0.9, 0.05), 1.3)};
    shared_door(s.rooms[below], r);
    table(s.extra, xb0 + Wb * 0.45, y + L * 0.55, 1.4, 0.7, 0.74, j(0, 0.1));
    against_wall(s.extra, r.polygon[3], r.polygon[0], j(0.8, 0.2), 1.2, 0.45, 1.9, false);  // a cabinet on the west wall
    s.scans.push_back(scanner(j, xb0 + Wb * 0.6, y + L * 0.35));
    s.rooms.push_back(r);
    below = s.rooms.size() - 1;
    y += L + ti;
  }
  return s;
}

// Rooms in a row with different ceiling heights (a low room, a tall meeting room).
SceneSpec heights(Jitter& j, int n) {
  SceneSpec s = floor_plan(j, n);
  const double hs[] = {2.6, 3.2, 2.8, 3.0, 2.5};
  for (std::size_t i = 0; i < s.rooms.size(); ++i) s.rooms[i].ceiling_z = j(hs[i % 5], 0.05);
  return s;
}

// Downstand beams and a duct under the ceiling, a tall shelf standing off a wall, a free
// column, a cabinet row against a wall: none of them is a wall.
SceneSpec beams(Jitter& j) {
  SceneSpec s;
  const double W = j(7.5, 0.4), D = j(5.5, 0.3), H = j(3.0, 0.05), t = 0.25;
  RoomSpec r = box_room("R1", 0, 0, W, D, H, t);
  r.openings[0] = {window(j(1.2, 0.2), 1.4, 0.9, 1.4), window(j(W - 2.8, 0.2), 1.4, 0.9, 1.4)};
  r.openings[2] = {door(j(W - 1.8, 0.2), 0.9, 2.05, true)};
  auto& p = r.polygon;
  // Two beams across the room (y direction) and one along x, 35-50 cm deep.
  for (double fx : {0.35, 0.68}) {
    const double bx = W * fx + j(0, 0.2), depth = j(0.42, 0.07);
    s.extra.push_back(box({bx - 0.15, 0, H - depth}, {bx + 0.15, D, H}, clutter, next_instance++));
  }
  // A duct along the south wall, 0.85 m in front of it, under the ceiling.
  s.extra.push_back(box({0.3, 0.85, H - 0.45}, {W - 0.3, 1.25, H - 0.1}, clutter, next_instance++));
  // A tall shelf standing 0.2 m off the north wall; a cabinet row against the east wall.
  against_wall(s.extra, p[2], p[3], j(0.6, 0.2), W * 0.4, 0.4, j(2.3, 0.1), true, 0.2, 0.7);
  against_wall(s.extra, p[1], p[2], j(0.5, 0.1), D - 1.2, 0.6, 0.9, false);
  // A free-standing column, floor to ceiling, east of the scanner: west of it, it stood in
  // the only scanner's line to the door, which no method could then find.
  const double cxp = W * 0.62 + j(0, 0.3), cyp = D * 0.6 + j(0, 0.2);
  s.extra.push_back(box({cxp - 0.2, cyp - 0.2, 0}, {cxp + 0.2, cyp + 0.2, H}, clutter, next_instance++));
  table(s.extra, W * 0.3, D * 0.5, 1.6, 0.8, 0.74);
  s.rooms.push_back(r);
  s.scans.push_back(scanner(j, W * 0.6, D * 0.35));
  return s;
}

}  // namespace

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> n = {"office", "seminar", "basement", "lshape", "skewed", "multiscan", "large", "floor", "corridor", "heights", "beams", "storey"};
  return n;
}

SceneSpec make_preset(const std::string& name, std::mt19937_64& rng, int rooms) {
  next_instance = 1000;
  Jitter j{rng};
  SceneSpec s;
  if (name == "office") s = office(j);
  else if (name == "seminar") s = seminar(j);
  else if (name == "basement") s = basement(j, 1);
  else if (name == "multiscan") s = basement(j, 4);
  else if (name == "lshape") s = lshape(j);
  else if (name == "skewed") s = skewed(j);
  else if (name == "large") s = large(j);
  else if (name == "floor") s = floor_plan(j, rooms > 0 ? rooms : 3);
  else if (name == "corridor") s = corridor(j, rooms > 0 ? rooms : 3);
  else if (name == "heights") s = heights(j, rooms > 0 ? rooms : 3);
  else if (name == "beams") s = beams(j);
  else if (name == "storey") s = storey(j, rooms > 0 ? rooms : 5);
  else {
    std::string known;
    for (auto& k : preset_names()) known += (known.empty() ? "" : ", ") + k;
    throw std::invalid_argument("unknown preset '" + name + "'; known presets: " + known);
  }
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (auto& r : s.rooms)
    for (auto& p : r.polygon) x0 = std::min(x0, p.x), y0 = std::min(y0, p.y), x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
  outside_world(s.extra, j, x0, y0, x1, y1, s.rooms[0].floor_z - 0.3);
  return s;
}

}  // namespace roomtrace::synth
