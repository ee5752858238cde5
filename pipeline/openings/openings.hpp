#pragma once
// Opening detection (stage `openings.svm`, after Adan & Huber 2011): rectangles from the
// edges of each wall's depth image, 14 (+2) features each, an RBF SVM, clustering, one
// best candidate per cluster, window or door.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/occlusion/occlusion.hpp"
#include "pipeline/room/room.hpp"

namespace roomtrace {

struct OpeningOptions {
  double min_width = 0.4, max_width = 3.0;    // m
  double min_height = 0.4, max_height = 2.6;  // m
  double min_area = 0.25;                     // m²
  double line_angle_deg = 5;                  // deg, lines this close to vertical/horizontal are kept
  double min_line = 0.2;                      // m, shortest Hough segment
  double line_gap = 0.06;                     // m, Hough gap bridged inside a segment
  double min_side_support = 0.5;              // fraction of each candidate side on edge pixels
  double door_floor_tolerance = 0.10;         // m, an opening whose bottom is this close to the floor is a door
  double door_min_height = 1.6;               // m, no origin known: a floor-reaching opening lower than this is none
  double leaf_coverage = 0.5;                 // fraction of a door-wide, door-high face beside a gap that a door leaf covers
  double shadow_cover = 0.4;                  // no origin known: a rectangle this much covered (10 cm bins) by points
                                              // 0.1-1.5 m in front of it is a shadow, not an opening
  double sieve_cols = 0.8, sieve_rows = 0.5;  // no origin known: a rectangle with points 0.1-1.5 m in front of this share of
                                              // its 10 cm columns and of its rows is behind open shelving, not an opening
  double min_head = 0.15;                     // m, no origin known: an opening's top is at least this far under the wall's top
                                              // (floor to top: a column's shadow; a band up to the top: the scan stopped short)
  double door_hidden_width = 0.8;             // m, no origin known: a closed leaf seen up to hidden cells is taken this wide
                                              // (the narrowest common door), the rest of it in those cells
  double pier = 0.16;                         // m, a band of plane-measured wall this wide across a rectangle splits it
  double recess = 0.045;                      // m, a cell whose nearest point lies deeper than this behind the wall plane is
                                              // recessed (a window pane), not wall: thinner than occlusion.distance
  double reveal = 0.01;                       // m, no origin known: a cell between this and `recess` behind the plane is
                                              // recessed too where 5 of its 8 neighbours are recessed or empty (a reveal, a
                                              // pane's frame); an edge cell holding a few points just behind stays wall.
                                              // The RGB-D profile and noisy clouds: = recess (job.cpp)
  int max_positions = 60;                     // distinct line positions per direction and wall (cap: pairs grow quadratically)
  int max_candidates = 20000;                 // per wall, after pruning (the best supported are kept)
  std::string model;                          // SVM file; empty = the model built into the binary
  std::string debug_dir;                      // when set: <id>_edges.png, _lines.png, _candidates.png per wall
  void check() const;
};

constexpr int kOpeningFeatures = 16;

struct Candidate {
  int x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // cell columns [x0, x1), rows from the bottom [y0, y1)
  std::array<float, kOpeningFeatures> f{};
  double score = 0, decision = 0;
  bool accepted = false;
};

struct Opening {
  std::string id, kind;  // window | door
  double u0 = 0, u1 = 0, v0 = 0, v1 = 0;  // m in the wall's grid frame (v up from the grid origin)
  double confidence = 0;
  std::vector<std::array<double, 3>> corners;  // world: bottom-left, top-left, top-right, bottom-right
  double width = 0, height = 0, sill = 0;
  std::string leaf;  // doors: "left" | "right" when an open leaf stands at that side into the room, else empty
};

struct WallOpenings {
  std::string surface;
  int lines = 0, positions_u = 0, positions_v = 0, candidates = 0, accepted = 0, clusters = 0;
  double seconds = 0;
  std::vector<Opening> openings;
};

struct OpeningsSummary {
  int candidates = 0, accepted = 0, openings = 0;
  double seconds = 0;
  std::string model;
  std::vector<std::string> warnings;
};

struct OpeningsResult {
  std::vector<WallOpenings> walls;  // one per wall surface, in the occlusion result's order
  OpeningsSummary summary;
};

// The features of every candidate of one wall (no SVM): what training and detection share.
std::vector<Candidate> wall_candidates(const SurfaceLabels& s, const OpeningOptions& opt, WallOpenings* stats = nullptr);

// Detects openings on the walls of `occ` and relabels their cells: opening cells become
// CellLabel::opening, every other empty cell becomes occluded (the inpainting mask;
// unobserved when no origin was known). With `cloud` (the points, any frame offset), an open
// door leaf standing into the room at one side of a floor-reaching gap confirms a door: the
// gap is accepted even where the SVM hesitated.
OpeningsResult detect_openings(OcclusionResult& occ, const RoomModel& room, const OpeningOptions& opt, const Context& ctx = {},
                               const PointCloud* cloud = nullptr);
// A storey's walls at once: floor_z per surface of `occ`. `points` serve the walls seen from
// no known origin only (one pass, before detection); the doors of the others get their leaves
// from DoorLeaves, which can share a later pass.
// `opposite`: pairs of surface ids that are the two faces of one wall (both orders): an
// opening goes through its wall, so where the other face sees its hole and, beside it, wall,
// this face's opening is trimmed to the hole (the part beside it is a shadow: an open leaf's
// at its hinge), or dropped when less than min_width is left.
OpeningsResult detect_openings(OcclusionResult& occ, const std::vector<double>& floor_z, const OpeningOptions& opt, const Context& ctx,
                               const PointSource* points, const std::vector<std::pair<std::string, std::string>>& opposite = {});

// The through-the-wall check above on openings already found (the opening cells of `ops`
// labeled CellLabel::opening): per wall of ops, each opening whose extent changes, with its
// new u range (m, its wall's grid frame). The end columns where the other face is wall (60 %
// of its cells there occupied) go, if that face sees the opening's hole somewhere in it.
struct ThroughTrim {
  std::size_t opening = 0;
  double u0 = 0, u1 = 0;
};
std::vector<std::vector<ThroughTrim>> through_wall(const OpeningsResult& ops, const OcclusionResult& occ,
                                                   const std::vector<std::pair<std::string, std::string>>& opposite);

// The open leaves of the doors found on walls seen from known origins: add() every chunk of
// one pass over the points (their offset given), then apply() sets each door's `leaf` (and
// raises its confidence) as detect_openings does with the points at hand.
class DoorLeaves {
 public:
  DoorLeaves(const OpeningsResult& ops, const OcclusionResult& occ, const OpeningOptions& opt, const Vec3d& offset);
  ~DoorLeaves();
  void add(const PointChunk& c);
  void apply(OpeningsResult& ops) const;
  bool empty() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> d_;
};

// Training: features and labels -> an RBF SVM with C and gamma by k-fold cross-validation;
// the scaling is stored in the file. Same inputs and seed, same file.
struct TrainReport {
  int samples = 0, positives = 0;
  double c = 0, gamma = 0, cv_accuracy = 0;
};
TrainReport train_opening_svm(const std::vector<std::array<float, kOpeningFeatures>>& x, const std::vector<int>& y,
                              std::uint64_t seed, const std::string& path);

}  // namespace roomtrace
