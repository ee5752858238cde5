#pragma once
// The storey (stage `room`): every room of one storey as a labelled plan. build_storey is a
// chain of steps, each a function of storey.cpp with its own result: levels (floor and ceiling
// layers), plan maps (grid, ceiling heights), candidates (vertical planes with their vertical
// coverage profile: beams, ducts, shelf fronts are no boundary), coverage (floor/ceiling/top
// hits, free space from scanner rays), complex (CGAL arrangement of the candidates' lines and
// the closing lines), evidence (per face and per edge), cut (inside/outside by max-flow),
// rooms (faces joined across edges with no wall or door), outlines, surfaces (per room floor,
// ceiling, walls), elements (walls shared by two rooms), door gaps (passages joining rooms).
#include <optional>
#include <string>
#include <vector>

#include "pipeline/room/room.hpp"

namespace roomtrace {

struct WallElement {            // one wall of the building: a room face and the faces of other rooms behind it
  std::string id;
  std::vector<std::string> faces;  // surface ids, the longest first (R5.W1, R1.W3, R2.W3)
  double thickness = 0;            // m, between its two sides (0 when only one side is known)
  std::array<double, 2> a{0, 0}, b{0, 0};  // in plan (world xy): the first face's base line, extended over every face
};

struct RoomLink {               // a passage in the plan: a door gap between two rooms, or a room to outside
  std::string id;               // D1, D2, ... (set by link_doors)
  std::string kind;             // door | open
  std::string a, b;             // room ids; b = "outside" for an exterior door
  std::array<double, 2> at{0, 0};  // its centre in plan
  double width = 0;             // m
  std::vector<std::string> openings;  // the door's openings on the room faces (one per face it was found on)
};

struct DoorSeen {               // a door the openings stage found on a room's wall
  std::string room, surface, opening;
  std::array<double, 3> centre{0, 0, 0}, normal{0, 0, 0};  // normal: the wall's, into `room`
  double width = 0;
};

struct StoreySummary {
  int planes_in = 0, horizontal = 0, vertical = 0, other = 0;
  int candidates = 0, faces = 0, inside_faces = 0, rooms = 0;
  std::vector<std::pair<std::string, int>> discarded;  // reason, count (planes)
  double floor_z = 0;
  double seconds = 0;
  std::vector<std::string> warnings;
};

struct Storey {
  std::vector<RoomModel> rooms;
  std::vector<WallElement> walls;
  std::vector<RoomLink> links;
  std::vector<std::array<double, 2>> scanners;  // plan positions (for plan.png)
  StoreySummary summary;
};

// scan_origins: each scan's scanner position when known (the cloud's attribute scan_id
// names each point's scan). Throws RoomError when no interior is found (the message says
// what was seen).
Storey build_storey(const PointCloud& cloud, const PlanesResult& planes, const std::vector<std::optional<Vec3d>>& scan_origins,
                    const RoomOptions& opt);

// The door graph from the doors found on the walls: a door joins its room and the room behind
// its wall (or the outside); one door seen from both faces of a wall is one link. The plan's
// door gaps that no found door explains stay. Replaces st.links.
void link_doors(Storey& st, const std::vector<DoorSeen>& doors, double max_wall_thickness);

}  // namespace roomtrace
