#pragma once
// Steps of build_storey (storey.cpp) that are tested on their own: their types and results.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/room/plan_complex.hpp"
#include "pipeline/room/storey.hpp"

namespace roomtrace::storey_steps {

// A wall candidate: coplanar vertical pieces, refit, with its vertical coverage profile.
struct Candidate {
  Eigen::Vector2d n, t;  // unit normal and direction in plan; n·p + d = 0
  double d = 0;
  Eigen::Vector3d n3 = Eigen::Vector3d::UnitX();  // the refit plane (3D unit normal, d3)
  double d3 = 0, rms = 0;
  std::vector<int> planes;
  std::vector<std::uint32_t> inliers;
  double s0 = 0, bin = 0.1;  // start of bin 0 along t, bin length
  std::vector<std::uint8_t> bins;  // per bin: none, partial, wall or lintel (storey.cpp)
  std::vector<std::array<double, 2>> barrier, doors;  // along t: wall (seen or bridged) and door gaps
  std::vector<std::array<double, 2>> necks;           // along t: door-wide gaps between walls, no lintel seen
  double wall_len = 0;
  double lo = 0, hi = 0;  // extent of the barrier along t
};

// The plan grid and what was seen over each cell.
struct PlanMaps {
  plan::Grid grid;
  std::vector<std::uint16_t> floor_hits, ceil_hits, free_hits, top_hits;
  std::vector<float> ceil_z;            // highest ceiling point per cell, NaN where none
  std::vector<std::uint8_t> raw_floor;  // any floor point in the cell (walls' feet too)
  double ceil_default = 0;              // median ceiling height (no local one known)
};

// candidates: the vertical planes `vert` merged into candidates with their profile, door
// gaps, bridged gaps and necks; a face only under the ceiling (beam, duct) or short of it
// (furniture) is counted in `discarded` and is no candidate.
std::vector<Candidate> find_candidates(const PointCloud& cloud, const std::vector<Plane>& planes, const std::vector<int>& vert, const PlanMaps& maps,
                                       double floor_z, const RoomOptions& opt, std::map<std::string, int>& discarded);

// run ends: where a candidate's seen run stops short of a crossing candidate that stands
// there, the gap is bridged when narrower than door_min_width, else (up to door_max_width) a
// neck: a passage by the corner.
void close_run_ends(std::vector<Candidate>& cands, const RoomOptions& opt);

// Evidence per face of the plan complex and per edge (gather_evidence in storey.cpp).
struct Evidence {
  std::vector<double> cells, evidence, cost_in, cost_out;  // per face
  std::vector<bool> forced;                                 // per face: holds a scanner
  std::vector<double> support, door_share, elen, edge_cost;  // per edge
  std::vector<int> edge_cand;                                // per edge: its best candidate (< 0: a closing line)
  std::vector<double> neck_share;                            // per edge: the share of it in a candidate's neck
  std::vector<double> neck_width;                            // per edge: the width of that neck (m)
};

// A room in the making: the complex's faces it joins and, once traced, its outline.
struct Proto {
  std::vector<int> faces;
  double area = 0;
  std::vector<P2> poly;
  std::vector<int> edge_cands;  // candidate per polygon edge (polygon[k] → polygon[k+1])
  double open_length = 0;       // m of outline to the outside with no wall seen
  double seen_through = 0;      // m of that open outline beyond which the scanners saw floor or free space
  bool closed = false;          // part of the outline lies on a closing line
};

// rooms: inside faces joined across edges with no wall into regions; necks (door-wide gaps
// with no lintel) split two room-sized regions only where the passage is narrower than both.
// face_room: per face its region (-1: none); split_at: the neck edges that split.
std::vector<Proto> join_rooms(const plan::Complex& cx, const plan::Grid& grid, const Evidence& ev, const std::vector<bool>& in, const RoomOptions& opt,
                              std::vector<int>& face_room, std::vector<std::size_t>& split_at, std::map<std::string, int>& discarded);

// twin faces: a neck in one face of a wall is bridged where the wall's other face (parallel,
// 3 cm to max_wall_thickness behind) is seen, and a door where the other face has its door gap.
void twin_faces(std::vector<Candidate>& cands, const RoomOptions& opt);

// outline: walls shorter than min_len leave a room's outline (a step between two rooms'
// lines goes with the shorter wall beside it; walls either side of it in line become one);
// cand holds each edge's candidate.
void simplify_outline(std::vector<P2>& poly, std::vector<int>& cand, double min_len);

// looked into: with scanners known, a region none of them stands in (nor within `reach` of
// its outline) and open over more than `open_max` m was seen from outside through that open
// side (a facade recess, a passage seen from the street): not a room. A scanner-less room
// closed by walls (seen through its door) is one.
bool seen_only_from_outside(const Proto& p, const std::vector<Vec3d>& origins, double open_max = 1.0, double reach = 0.5);

// elements: each room face with the faces of other rooms parallel and a wall's thickness
// behind it is one wall element (st.walls).
void wall_elements(Storey& st, const RoomOptions& opt);

// door gaps: a link per candidate door gap (and per neck in open_gaps, kind "open") between
// the rooms on its two sides, or a room and the outside (st.links).
void door_gaps(Storey& st, const std::vector<Candidate>& cands, const std::vector<std::pair<int, std::array<double, 2>>>& open_gaps,
               const RoomOptions& opt);

}  // namespace roomtrace::storey_steps
