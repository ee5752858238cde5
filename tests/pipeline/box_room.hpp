// A 4 x 3 x 2.5 m box room for the occlusion and openings tests: walls CCW from (0, 0)
// (W1 y = 0, W3 y = 3), surfaces as build_room writes them.
#pragma once

#include <cmath>
#include <string>

#include "pipeline/room/room.hpp"

namespace rt_test {

inline roomtrace::RoomModel box_room() {
  using roomtrace::RoomSurface;
  roomtrace::RoomModel r;
  const double W = 4, D = 3, H = 2.5;
  r.polygon = {{0, 0}, {W, 0}, {W, D}, {0, D}};
  r.floor_z = 0, r.ceiling_z = H;
  for (int k = 0; k < 4; ++k) {
    auto a = r.polygon[k], b = r.polygon[(k + 1) % 4];
    const double L = std::hypot(b[0] - a[0], b[1] - a[1]), dx = (b[0] - a[0]) / L, dy = (b[1] - a[1]) / L;
    RoomSurface s;
    s.id = "R1.W" + std::to_string(k + 1), s.kind = "wall", s.normal = {-dy, dx, 0};
    s.d = -(s.normal[0] * a[0] + s.normal[1] * a[1]);
    s.corners = {{a[0], a[1], 0}, {a[0], a[1], H}, {b[0], b[1], H}, {b[0], b[1], 0}};
    r.surfaces.push_back(s);
  }
  RoomSurface f;
  f.id = "R1.F", f.kind = "floor", f.normal = {0, 0, 1}, f.d = 0, f.corners = {{0, 0, 0}, {W, 0, 0}, {W, D, 0}, {0, D, 0}};
  RoomSurface c = f;
  c.id = "R1.C", c.kind = "ceiling", c.normal = {0, 0, -1}, c.d = H, c.corners = {{0, D, H}, {W, D, H}, {W, 0, H}, {0, 0, H}};
  r.surfaces.push_back(f), r.surfaces.push_back(c);
  return r;
}

}  // namespace rt_test
