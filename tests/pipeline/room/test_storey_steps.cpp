// Steps of the storey on their own: a wall's profile (door gap under a lintel, a doorway with
// no lintel, a beam that is no wall), walls nearly in line kept apart, wall elements from two rooms' faces, door links.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "pipeline/room/storey_steps.hpp"

using namespace roomtrace;
using namespace roomtrace::storey_steps;

namespace {
// x extent in plan of an interval along a candidate.
std::array<double, 2> x_range(const Candidate& c, const std::array<double, 2>& g) {
  const double a = (-c.d * c.n + g[0] * c.t).x(), b = (-c.d * c.n + g[1] * c.t).x();
  return {std::min(a, b), std::max(a, b)};
}

RoomSurface face(const std::string& id, double x0, double y0, double x1, double y1, std::array<double, 3> n) {
  RoomSurface w;
  w.id = id, w.kind = "wall", w.normal = n, w.d = -(n[0] * x0 + n[1] * y0);
  w.corners = {{x0, y0, 0}, {x0, y0, 2.8}, {x1, y1, 2.8}, {x1, y1, 0}};
  return w;
}

RoomModel box(const std::string& id, double x0, double y0, double x1, double y1) {
  RoomModel r;
  r.id = id;
  r.polygon = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
  return r;
}

// A wall along y = 0 from x 0 to len, 2.8 m high, with no points over x0-x1 below z_hole.
struct WallCloud {
  PointCloud cloud;
  std::vector<Plane> planes;
};
WallCloud wall_with_hole(double len, double x0, double x1, double z_hole) {
  WallCloud w;
  w.cloud.set_offset({0, 0, 0});
  w.planes.resize(1);
  w.planes[0].normal = {0, 1, 0}, w.planes[0].d = 0, w.planes[0].centroid = {len / 2, 0, 1.4};
  for (double x = 0.025; x < len; x += 0.05)
    for (double z = 0.025; z < 2.8; z += 0.05) {
      if (x > x0 && x < x1 && z < z_hole) continue;
      w.planes[0].inliers.push_back(static_cast<std::uint32_t>(w.cloud.size()));
      w.cloud.add_world(x, 0, z);
    }
  return w;
}
}  // namespace

TEST(StoreySteps, CandidateProfileFindsTheDoorGapTheNeckAndNoBeam) {
  // A 6 m wall at y = 0, 2.8 m high: a door x 1.0-1.9 under a lintel from 2.05 m, a doorway
  // x 3.5-4.4 to the ceiling; a beam's face at y = 3, only 2.4-2.8 m.
  PointCloud cloud;
  cloud.set_offset({0, 0, 0});
  std::vector<Plane> planes(2);
  planes[0].normal = {0, 1, 0}, planes[0].d = 0, planes[0].centroid = {3, 0, 1.4};
  planes[1].normal = {0, 1, 0}, planes[1].d = -3, planes[1].centroid = {3, 3, 2.6};
  for (double x = 0.025; x < 6; x += 0.05)
    for (double z = 0.025; z < 2.8; z += 0.05) {
      if (x > 1.0 && x < 1.9 && z < 2.05) continue;
      if (x > 3.5 && x < 4.4) continue;
      planes[0].inliers.push_back(static_cast<std::uint32_t>(cloud.size()));
      cloud.add_world(x, 0, z);
    }
  for (double x = 0.025; x < 6; x += 0.05)
    for (double z = 2.425; z < 2.8; z += 0.05) {
      planes[1].inliers.push_back(static_cast<std::uint32_t>(cloud.size()));
      cloud.add_world(x, 3, z);
    }
  PlanMaps maps;
  maps.grid = {-1, -1, 0.1, 80, 60};
  maps.ceil_z.assign(maps.grid.size(), 2.8f);
  maps.raw_floor.assign(maps.grid.size(), 1);  // the floor seen everywhere, also through both gaps
  maps.ceil_default = 2.8;
  std::map<std::string, int> discarded;
  const std::vector<Candidate> c = find_candidates(cloud, planes, {0, 1}, maps, 0.0, RoomOptions{}, discarded);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(discarded["vertical, only under the ceiling (beam, duct, bulkhead)"], 1);
  ASSERT_EQ(c[0].doors.size(), 1u);
  const auto door = x_range(c[0], c[0].doors[0]);
  EXPECT_NEAR(door[0], 1.0, 0.1);
  EXPECT_NEAR(door[1], 1.9, 0.1);
  ASSERT_EQ(c[0].necks.size(), 1u);
  const auto neck = x_range(c[0], c[0].necks[0]);
  EXPECT_NEAR(neck[0], 3.5, 0.1);
  EXPECT_NEAR(neck[1], 4.4, 0.1);
  EXPECT_NEAR(c[0].wall_len, 6 - 0.9 - 0.9, 0.25);
}

TEST(StoreySteps, TwoRoomsWallsNearlyInLineAcrossACorridorStayTwoCandidates) {
  // x = 0: a room's wall y 0-4.5; across a corridor (y 4.6-6.5) another room's wall, 3.7 cm
  // off that line, y 6.6-15. The longer wall's plane also holds the strips where the
  // corridor's ceiling and its two walls cross its line (points within the inlier distance).
  PointCloud cloud;
  cloud.set_offset({0, 0, 0});
  std::vector<Plane> planes(2);
  planes[0].normal = {1, 0, 0}, planes[0].d = -0.037, planes[0].centroid = {0.037, 10.8, 1.4};
  planes[1].normal = {1, 0, 0}, planes[1].d = 0, planes[1].centroid = {0, 2.25, 1.4};
  auto add = [&](int k, double x, double y, double z) {
    planes[k].inliers.push_back(static_cast<std::uint32_t>(cloud.size()));
    cloud.add_world(x, y, z);
  };
  for (double z = 0.025; z < 2.8; z += 0.05) {
    for (double y = 6.625; y < 15; y += 0.05) add(0, 0.037, y, z);
    for (double y = 0.025; y < 4.5; y += 0.05) add(1, 0, y, z);
    for (double x = 0.025; x < 0.055; x += 0.02) add(0, x, 4.6, z), add(0, x, 6.5, z);  // the corridor's walls
  }
  for (double y = 4.6; y < 6.5; y += 0.03) add(0, 0.04, y, 2.6);  // its suspended ceiling
  PlanMaps maps;
  maps.grid = {-1, -1, 0.1, 30, 170};
  maps.ceil_z.assign(maps.grid.size(), 2.8f);
  maps.raw_floor.assign(maps.grid.size(), 1);
  maps.ceil_default = 2.8;
  std::map<std::string, int> discarded;
  const std::vector<Candidate> c = find_candidates(cloud, planes, {0, 1}, maps, 0.0, RoomOptions{}, discarded);
  ASSERT_EQ(c.size(), 2u);
  std::vector<double> at;
  for (const auto& k : c) at.push_back(std::fabs(k.d));
  std::sort(at.begin(), at.end());
  EXPECT_NEAR(at[0], 0.0, 0.005);  // each room's wall where its own points are
  EXPECT_NEAR(at[1], 0.037, 0.005);
}

TEST(StoreySteps, TwoRoomsFacesBackToBackAreOneWallElementWithItsThickness) {
  Storey st;
  st.rooms = {box("R1", 0, 0, 4, 3), box("R2", 0, 3.12, 4, 6)};
  st.rooms[0].surfaces = {face("R1.W3", 4, 3, 0, 3, {0, -1, 0}), face("R1.W4", 0, 3, 0, 0, {1, 0, 0})};
  st.rooms[1].surfaces = {face("R2.W1", 0, 3.12, 4, 3.12, {0, 1, 0})};
  wall_elements(st, RoomOptions{});
  ASSERT_EQ(st.walls.size(), 2u);
  const WallElement& shared = st.walls[0].faces.size() == 2 ? st.walls[0] : st.walls[1];
  ASSERT_EQ(shared.faces.size(), 2u);
  EXPECT_EQ(shared.faces[0] == "R1.W3" ? shared.faces[1] : shared.faces[0], "R2.W1");
  EXPECT_NEAR(shared.thickness, 0.12, 1e-6);
}

TEST(StoreySteps, ANeckBetweenTwoRoomsIsAnOpenLinkAndADoorGapADoor) {
  Storey st;
  st.rooms = {box("R1", 0, 0, 4, 3), box("R2", 0, 3.12, 4, 6)};
  Candidate c;
  c.n = {0, 1}, c.d = -3.06, c.t = {-1, 0};
  c.doors = {{-1.0, -0.1}};  // x 0.1-1.0
  wall_elements(st, RoomOptions{});
  door_gaps(st, {c}, {{0, {-2.5, -1.6}}}, RoomOptions{});  // the neck: x 1.6-2.5
  ASSERT_EQ(st.links.size(), 2u);
  EXPECT_EQ(st.links[0].kind, "door");
  EXPECT_EQ(st.links[1].kind, "open");
  EXPECT_NEAR(st.links[1].at[0], 2.05, 1e-9);
  EXPECT_NEAR(st.links[1].width, 0.9, 1e-9);
  for (const RoomLink& l : st.links) {
    EXPECT_TRUE((l.a == "R1" && l.b == "R2") || (l.a == "R2" && l.b == "R1")) << l.a << " " << l.b;
  }
}

TEST(StoreySteps, AWallStoppingShortOfTheWallItMeetsIsClosedOrAPassageByTheCorner) {
  // A wall at x = 0, y 0-4; walls along x that stop short of it: y = 2 at x 0.45 (its last
  // points short of the corner), y = 3 at x 1.0 (a door by the corner), y = 1 at x 2.0 (open
  // floor), and y = 5 at x 0.5, past the end of the wall at x = 0 (nothing stands there).
  auto wall = [](Eigen::Vector2d n, double d, std::array<double, 2> run) {
    Candidate c;
    c.n = n, c.d = d, c.t = {-n.y(), n.x()};
    c.barrier = {run};
    c.lo = run[0], c.hi = run[1];
    return c;
  };
  // Along y = k the direction is t = (-1, 0): x 0.45-3 is s -3 to -0.45.
  std::vector<Candidate> c = {wall({1, 0}, 0, {0, 4}), wall({0, 1}, -2, {-3, -0.45}), wall({0, 1}, -3, {-3, -1.0}),
                              wall({0, 1}, -1, {-3, -2.0}), wall({0, 1}, -5, {-3, -0.5})};
  close_run_ends(c, RoomOptions{});
  EXPECT_NEAR(x_range(c[1], {c[1].lo, c[1].hi})[0], 0.0, 1e-9);  // bridged to the corner
  EXPECT_TRUE(c[1].necks.empty());
  ASSERT_EQ(c[2].necks.size(), 1u);  // a door-wide passage by the corner
  EXPECT_NEAR(x_range(c[2], c[2].necks[0])[0], 0.0, 1e-9);
  EXPECT_NEAR(x_range(c[2], c[2].necks[0])[1], 1.0, 1e-9);
  EXPECT_NEAR(x_range(c[2], {c[2].lo, c[2].hi})[0], 1.0, 1e-9);
  for (int k : {3, 4}) {
    EXPECT_TRUE(c[k].necks.empty()) << k;
    EXPECT_EQ(c[k].barrier.size(), 1u) << k;
  }
  EXPECT_EQ(c[0].barrier.size(), 1u);  // the wall at x = 0 meets nothing past its ends
}

TEST(StoreySteps, AWallsLastStubPastItsDoorStillClosesTheGapToTheCorner) {
  // Storey seed 5404: an office wall along y = 0 seen from x 0.52 to 0.62, a door x 0.62-1.52,
  // then wall to x 4.6; the wall at x = 0 stands across its end. The 52 cm to the corner
  // (hidden by the door's leaf) is no passage: bridged, though the last run is only 10 cm.
  // A jamb's 10 cm return alone, 0.3 m from a wall, closes nothing.
  Candidate w, c, jamb;
  w.n = {1, 0}, w.d = 0, w.t = {0, 1}, w.barrier = {{-2, 2}}, w.lo = -2, w.hi = 2;
  c.n = {0, 1}, c.d = 0, c.t = {-1, 0};  // along y = 0, s = -x
  c.barrier = {{-4.6, -1.52}, {-1.52, -0.62}, {-0.62, -0.52}};
  c.doors = {{-1.52, -0.62}};
  c.lo = -4.6, c.hi = -0.52;
  jamb.n = {0, 1}, jamb.d = -1.5, jamb.t = {-1, 0}, jamb.barrier = {{-0.4, -0.3}}, jamb.lo = -0.4, jamb.hi = -0.3;
  std::vector<Candidate> cs = {w, c, jamb};
  close_run_ends(cs, RoomOptions{});
  EXPECT_NEAR(x_range(cs[1], {cs[1].lo, cs[1].hi})[0], 0.0, 1e-9);  // closed to the corner
  EXPECT_TRUE(cs[1].necks.empty());
  EXPECT_NEAR(cs[2].hi, -0.3, 1e-9);  // the jamb's return: left as it is
  EXPECT_TRUE(cs[2].necks.empty());
}

TEST(StoreySteps, AShadowAlongTheLineAcrossACorridorLeavesTheCorridorOpen) {
  // Two rooms' walls in line at y = 0 (x 0-3 and 5-8) across a 2 m corridor under a bulkhead
  // (only 2.4-2.8 m across it). The floor is seen across the corridor but for a shadow
  // along the line (the line and a cell to either side): open floor. A shelf in front hides
  // the line and its own side deeply while the far side is seen: bridged.
  const auto [cloud, planes] = wall_with_hole(8, 3, 5, 2.4);
  auto corridor_bridged = [&](int first_row, int last_row) {
    PlanMaps maps;
    maps.grid = {-1, -1, 0.1, 100, 20};
    maps.ceil_z.assign(maps.grid.size(), 2.8f);
    maps.raw_floor.assign(maps.grid.size(), 1);
    for (int j = first_row; j <= last_row; ++j)  // row 10 holds y = 0
      for (int i = 0; i < 100; ++i) maps.raw_floor[static_cast<std::size_t>(j) * 100 + i] = 0;
    maps.ceil_default = 2.8;
    std::map<std::string, int> discarded;
    const std::vector<Candidate> c = find_candidates(cloud, planes, {0}, maps, 0.0, RoomOptions{}, discarded);
    EXPECT_EQ(c.size(), 1u);
    double in_corridor = 0;
    for (auto& b : c[0].barrier) {
      const auto x = x_range(c[0], b);
      in_corridor += std::max(0.0, std::min(x[1], 4.8) - std::max(x[0], 3.2));
    }
    return in_corridor > 1.0;
  };
  EXPECT_FALSE(corridor_bridged(10, 10));  // the shadow on the line only
  EXPECT_FALSE(corridor_bridged(9, 11));   // a 30 cm band: the line and a cell to either side
  EXPECT_TRUE(corridor_bridged(10, 15));   // a shelf: the line and 50 cm on one side hidden
  EXPECT_TRUE(corridor_bridged(5, 10));    // the same on the other side
}

TEST(StoreySteps, ATallCupboardAgainstAWallIsNoDoorGapThoughTheNextRoomsFloorIsSeen) {
  // A 6 m wall at y = 0, 2.8 m high, seen only above 2.0 m over x 2.0-3.2 (a tall cupboard
  // in front of it): a lintel-like strip over a door-wide hole. The cupboard's room (y < 0)
  // has its floor hidden for 60 cm in front of the wall; the next room's floor (y > 0) is
  // seen right behind the wall. No door: the gap is the wall hidden, bridged.
  const auto [cloud, planes] = wall_with_hole(6, 2.0, 3.2, 2.0);
  PlanMaps maps;
  maps.grid = {-1, -1, 0.1, 80, 20};  // row 10 holds y = 0
  maps.ceil_z.assign(maps.grid.size(), 2.8f);
  maps.raw_floor.assign(maps.grid.size(), 1);
  for (int j = 4; j <= 10; ++j)
    for (int i = 28; i < 44; ++i) maps.raw_floor[static_cast<std::size_t>(j) * 80 + i] = 0;
  maps.ceil_default = 2.8;
  std::map<std::string, int> discarded;
  const std::vector<Candidate> c = find_candidates(cloud, planes, {0}, maps, 0.0, RoomOptions{}, discarded);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_TRUE(c[0].doors.empty());
  double barred = 0;
  for (auto& b : c[0].barrier) {
    const auto x = x_range(c[0], b);
    barred += std::max(0.0, std::min(x[1], 3.2) - std::max(x[0], 2.0));
  }
  EXPECT_GT(barred, 1.0);  // the cupboard's stretch stays wall
}

TEST(StoreySteps, AShortStepBetweenTwoFacesInLineLeavesOneWallAndARealStepStays) {
  // A corridor's side at y = 0 from x 0 to 21, with a 12 cm piece of a second candidate 7 mm
  // off it at x 13.29-13.41 (storey seed 5320 gave a 12 cm and a 0 cm wall there).
  std::vector<P2> poly = {{0, 0}, {13.29, 0}, {13.41, 0.007}, {13.41, 0}, {21, 0}, {21, 2}, {0, 2}};
  std::vector<int> cand = {0, 5, 6, 0, 1, 2, 3};
  simplify_outline(poly, cand, 0.2);
  ASSERT_EQ(poly.size(), 4u);
  EXPECT_EQ(cand[0], 0);  // the side, one edge from x 0 to 21
  EXPECT_NEAR(poly[0][0], 0, 1e-9);
  EXPECT_NEAR(poly[1][0], 21, 1e-9);
  EXPECT_NEAR(poly[1][1], 0, 1e-9);
  // A 15 cm step between two walls 15 cm apart stays (both walls longer than min_len).
  std::vector<P2> step = {{0, 0}, {5, 0}, {5, 0.15}, {10, 0.15}, {10, 4}, {0, 4}};
  std::vector<int> sc = {0, 1, 2, 3, 4, 5};
  simplify_outline(step, sc, 0.1);
  EXPECT_EQ(step.size(), 6u);
  // The same step under min_len goes with the shorter wall beside it: a rectangle.
  std::vector<P2> s2 = {{0, 0}, {4, 0}, {4, 0.15}, {10, 0.15}, {10, 4}, {0, 4}};
  std::vector<int> c2 = {0, 1, 2, 3, 4, 5};
  simplify_outline(s2, c2, 0.2);
  ASSERT_EQ(s2.size(), 4u);
  for (auto& p : s2) EXPECT_TRUE(std::fabs(p[1] - 0.15) < 1e-9 || std::fabs(p[1] - 4) < 1e-9) << p[0] << " " << p[1];
}

TEST(StoreySteps, ASpikeOfTheComplexLeavesTheOutlineAndAnAcuteCornerStays) {
  // A 5 x 4 m room whose east side carries a 0.8 m sliver at 7 degrees (sample3 had them).
  std::vector<P2> poly = {{0, 0}, {5, 0}, {5, 2}, {5.8, 2.05}, {5, 2.1}, {5, 4}, {0, 4}};
  std::vector<int> cand = {0, 1, 2, 3, 1, 4, 5};
  simplify_outline(poly, cand, 0.2);
  ASSERT_EQ(poly.size(), 4u);
  for (auto& p : poly) EXPECT_LE(p[0], 5 + 1e-9);
  EXPECT_EQ(std::count(cand.begin(), cand.end(), 1), 1);  // the east side is one wall
  // A wedge-shaped room's 14 degree corner, 2.5 m across at its base, stays.
  std::vector<P2> wedge = {{0, 0}, {10, 0}, {0, 2.5}, {-1, 1.2}};
  std::vector<int> wc = {0, 1, 2, 3};
  simplify_outline(wedge, wc, 0.2);
  EXPECT_EQ(wedge.size(), 4u);
}

TEST(StoreySteps, ACorridorGoingOnThroughANeckIsOneRoomAnOfficeBehindADoorWideNeckIsItsOwn) {
  // An L-shaped corridor 1.3 m wide (x 0-6 along y 0-1.3, then x 4.7-6 up to y 7) whose inner
  // wall line x = 4.7 is drawn on across its first leg: a 1.3 m neck as wide as the corridor
  // (sample2's L-corridor was cut there). A 3 x 3.7 m office north of the first leg opens on
  // it through a 0.9 m neck (a doorway with no lintel seen).
  std::vector<plan::Segment> segs;
  auto seg = [&](double x0, double y0, double x1, double y1) { segs.push_back({{x0, y0}, {x1, y1}, 0}); };
  seg(0, 0, 6, 0), seg(6, 0, 6, 7), seg(6, 7, 4.7, 7), seg(4.7, 7, 4.7, 1.3), seg(4.7, 1.3, 4.7, 0);
  seg(0, 0, 0, 5), seg(0, 5, 3, 5), seg(3, 5, 3, 1.3);
  seg(0, 1.3, 1.0, 1.3), seg(1.0, 1.3, 1.9, 1.3), seg(1.9, 1.3, 3, 1.3), seg(3, 1.3, 4.7, 1.3);
  const plan::Grid grid{-1, -1, 0.1, 90, 90};
  const plan::Complex cx = plan::build_complex(segs, grid);
  const int nf = static_cast<int>(cx.face_area.size());
  ASSERT_EQ(nf, 3);
  Evidence ev;
  ev.cells.assign(nf, 0), ev.evidence.assign(nf, 1.0), ev.cost_in.assign(nf, 0), ev.cost_out.assign(nf, 0), ev.forced.assign(nf, false);
  for (int f : cx.cell_face)
    if (f >= 0) ev.cells[f] += 1;
  const std::size_t ne = cx.edges.size();
  ev.support.assign(ne, 1.0), ev.door_share.assign(ne, 0), ev.elen.assign(ne, 0), ev.edge_cost.assign(ne, 0), ev.edge_cand.assign(ne, 0);
  ev.neck_share.assign(ne, 0), ev.neck_width.assign(ne, 0);
  for (std::size_t k = 0; k < ne; ++k) {
    const P2 a = cx.vertices[cx.edges[k].v0], b = cx.vertices[cx.edges[k].v1];
    ev.elen[k] = std::hypot(b[0] - a[0], b[1] - a[1]);
    const double mx = 0.5 * (a[0] + b[0]), my = 0.5 * (a[1] + b[1]);
    const bool bend = std::fabs(mx - 4.7) < 1e-6 && my < 1.3, door = std::fabs(my - 1.3) < 1e-6 && mx > 1.0 && mx < 1.9;
    if (bend || door) ev.support[k] = 0, ev.neck_share[k] = 1, ev.neck_width[k] = bend ? 1.3 : 0.9;
  }
  const std::vector<bool> in(nf, true);
  std::vector<int> face_room;
  std::vector<std::size_t> split_at;
  std::map<std::string, int> discarded;
  const std::vector<Proto> rooms = join_rooms(cx, grid, ev, in, RoomOptions{}, face_room, split_at, discarded);
  ASSERT_EQ(rooms.size(), 2u);
  auto room_at = [&](double x, double y) { return face_room[cx.cell_face[grid.index(x, y)]]; };
  EXPECT_EQ(room_at(2, 0.65), room_at(5.35, 6));  // the corridor's two legs: one room
  EXPECT_NE(room_at(1.5, 3), room_at(2, 0.65));   // the office its own
  ASSERT_EQ(split_at.size(), 1u);                  // split at its doorway only
  const P2 a = cx.vertices[cx.edges[split_at[0]].v0];
  EXPECT_NEAR(a[1], 1.3, 1e-9);
  EXPECT_NEAR(rooms[room_at(1.5, 3)].area, 3 * 3.7, 1e-6);
}

TEST(StoreySteps, ANeckBehindTheWallsOtherFaceIsThatFacesDoorAndWall) {
  // Corridor seed 5140: a 12 cm wall along x, the office face at y = 0.12 hidden from the
  // corner (x 0) to its door's far jamb (x 1.41) by the open leaf: a 1.41 m neck. The corridor
  // face at y = 0 is seen over x 0-0.61 and 1.41-6 with its door gap x 0.61-1.41. Another
  // wall's faces 12 cm apart both open over x 3-4 (a doorway to the ceiling): a neck stays.
  auto face = [](double y, std::vector<int> wall_bins, std::vector<std::array<double, 2>> barrier) {
    Candidate c;
    c.n = {0, 1}, c.d = -y, c.t = {-1, 0};  // s = -x
    c.s0 = -6, c.bin = 0.1;
    c.bins.assign(60, 0);
    for (int b : wall_bins) c.bins[b] = 2;  // wall
    c.barrier = barrier;
    c.lo = barrier.front()[0], c.hi = barrier.back()[1];
    return c;
  };
  std::vector<int> office_bins, corridor_bins;
  for (int b = 0; b < 60; ++b) {
    const double x = -(-6 + (b + 0.5) * 0.1);
    if (x > 1.41) office_bins.push_back(b);
    if (x < 0.61 || x > 1.41) corridor_bins.push_back(b);
  }
  Candidate office = face(0.12, office_bins, {{-6, -1.41}});
  office.necks = {{-1.41, 0}};
  Candidate corridor = face(0, corridor_bins, {{-6, -1.41}, {-1.41, -0.61}, {-0.61, 0}});
  corridor.doors = {{-1.41, -0.61}};
  std::vector<int> open_bins;
  for (int b = 0; b < 60; ++b)
    if (std::fabs(-(-6 + (b + 0.5) * 0.1) - 3.5) > 0.5) open_bins.push_back(b);
  Candidate a = face(5.0, open_bins, {{-6, -4}, {-3, 0}}), b = face(5.12, open_bins, {{-6, -4}, {-3, 0}});
  a.necks = {{-4, -3}}, b.necks = {{-4, -3}};
  std::vector<Candidate> cs = {office, corridor, a, b};
  twin_faces(cs, RoomOptions{});
  EXPECT_TRUE(cs[0].necks.empty());
  ASSERT_EQ(cs[0].doors.size(), 1u);  // the office face takes the corridor face's door
  EXPECT_NEAR(x_range(cs[0], cs[0].doors[0])[0], 0.61, 0.011);
  EXPECT_NEAR(x_range(cs[0], cs[0].doors[0])[1], 1.41, 0.011);
  EXPECT_NEAR(x_range(cs[0], {cs[0].lo, cs[0].hi})[0], 0.0, 1e-9);  // walled to the corner
  EXPECT_EQ(cs[1].doors.size(), 1u);  // the corridor face as it was
  for (int k : {2, 3}) {
    ASSERT_EQ(cs[k].necks.size(), 1u) << k;  // a doorway through both faces stays a neck
    EXPECT_NEAR(x_range(cs[k], cs[k].necks[0])[0], 3.0, 1e-9) << k;
    EXPECT_NEAR(x_range(cs[k], cs[k].necks[0])[1], 4.0, 1e-9) << k;
  }
}

// A region open on one side and looked into by scanners that all stand outside it (a
// covered passage or a facade recess seen from the street) is no room; the same region with
// a scanner in it or in its doorway is, and so is a closed room no scanner stands in (its
// floor seen through its door), and any region when no scanner is known.
TEST(StoreySteps, ARegionOpenOnASideWithEveryScannerOutsideIsNoRoom) {
  Proto p;
  p.poly = {{0, 1}, {5, 1}, {5, 4}, {0, 4}};
  p.open_length = 4.5;  // the y = 1 side, toward the scanners
  const std::vector<Vec3d> street = {{0, 0, 0}, {1.6, 0, 0}, {3.4, 0.1, 0}};
  EXPECT_TRUE(seen_only_from_outside(p, street));
  EXPECT_FALSE(seen_only_from_outside(p, {{2.5, 2.5, 0}}));           // a scanner inside
  EXPECT_FALSE(seen_only_from_outside(p, {{0, 0, 0}, {2.5, 0.7, 0}}));  // one in its opening
  EXPECT_FALSE(seen_only_from_outside(p, {}));                         // no origins known
  p.open_length = 0.6;                                                 // closed but for a door
  EXPECT_FALSE(seen_only_from_outside(p, street));
}
