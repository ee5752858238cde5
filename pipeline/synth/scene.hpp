#pragma once
// Solids of a generated interior and a BVH to cast rays against them (internal to synth).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace roomtrace::synth {

using V3 = std::array<double, 3>;
inline V3 operator+(V3 a, V3 b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline V3 operator-(V3 a, V3 b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline V3 operator*(V3 a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline double dot(V3 a, V3 b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Per-point class written to the PLYs (the `label` property).
enum Label : std::uint8_t { floor_ = 0, ceiling = 1, wall = 2, window_frame = 3, door = 4, clutter = 5, outside = 6 };
const char* label_name(int l);

struct Solid {
  enum Kind : std::uint8_t { box, cylinder, sphere } kind = box;
  // box: centre, half extents in its frame, yaw about z (rad).
  // cylinder: centre, axis (0 x, 1 y, 2 z), radius = half[0], half length = half[1].
  // sphere: centre, radius = half[0].
  V3 centre{0, 0, 0}, half{0, 0, 0};
  double yaw = 0;
  int axis = 2;
  std::uint8_t label = clutter;
  std::int32_t instance = 0;
  int room = -1;  // floor/ceiling slabs: hits outside this room's polygon are labeled outside
};

struct Hit {
  double t = 0;
  int solid = -1;
};

class Scene {
 public:
  std::vector<Solid> solids;
  void build();  // the BVH; call after adding solids
  // Nearest hit with t in (tmin, tmax); solid = -1 when none.
  Hit cast(const V3& o, const V3& d, double tmin, double tmax) const;

 private:
  struct Node {
    double lo[3], hi[3];
    int left = -1, right = -1, first = 0, count = 0;
  };
  int build_node(int first, int count, int depth);
  std::vector<Node> nodes_;
  std::vector<int> order_;
  std::vector<std::array<double, 6>> bounds_;
};

// Axis-aligned wall box helpers used by the presets.
Solid box(V3 lo, V3 hi, std::uint8_t label, std::int32_t instance);
Solid oriented_box(V3 centre, V3 half, double yaw, std::uint8_t label, std::int32_t instance);

}  // namespace roomtrace::synth
