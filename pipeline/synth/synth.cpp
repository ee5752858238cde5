#include "pipeline/synth/synth.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <thread>
#include <unordered_map>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/point_cloud.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/imageio/png.hpp"
#include "pipeline/io/e57_writer.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/synth/spec.hpp"

namespace roomtrace {
using namespace synth;
using nlohmann::json;
namespace fs = std::filesystem;

void SynthOptions::check() const {
  auto bad = [](const std::string& f, double v, const std::string& rule) {
    throw OptionError("SynthOptions." + f + " = " + std::to_string(v) + ": " + rule);
  };
  if (step_deg < 0 || (step_deg > 0 && (step_deg < 0.01 || step_deg > 5))) bad("step_deg", step_deg, "must be 0 (preset default) or within [0.01, 5] degrees");
  if (!(noise_sigma >= 0 && noise_sigma < 0.1)) bad("noise_sigma", noise_sigma, "must be within [0, 0.1) m");
  if (!(max_range > 1)) bad("max_range", max_range, "must be above 1 m");
  if (!(fov_min_deg >= -90 && fov_min_deg < fov_max_deg && fov_max_deg <= 90)) bad("fov_min_deg", fov_min_deg, "need -90 <= fov_min_deg < fov_max_deg <= 90");
  if (!(cell >= 0.005 && cell <= 0.5)) bad("cell", cell, "must be within [0.005, 0.5] m");
  if (!(distance > 0 && distance < 1)) bad("distance", distance, "must be within (0, 1) m");
  if (rooms < 0 || rooms > 12) bad("rooms", rooms, "must be within [0, 12]");
  if (format != "ply" && format != "e57") throw OptionError("SynthOptions.format = '" + format + "': must be ply or e57");
  if (!(spacing >= 0.005 && spacing <= 0.5)) bad("spacing", spacing, "must be within [0.005, 0.5] m");
  if (!(crop_margin >= 0 && crop_margin <= 2)) bad("crop_margin", crop_margin, "must be within [0, 2] m");
  if (merged && format != "ply") throw OptionError("SynthOptions.format = '" + format + "': a merged cloud is written as one PLY (format ply)");
}

const std::vector<std::string>& synth_presets() { return preset_names(); }

namespace synth {

bool inside_polygon(const std::vector<V2>& poly, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    if ((poly[i].y > y) != (poly[j].y > y) &&
        x < (poly[j].x - poly[i].x) * (y - poly[i].y) / (poly[j].y - poly[i].y) + poly[i].x)
      in = !in;
  }
  return in;
}

namespace {
double cross2(V2 a, V2 b) { return a.x * b.y - a.y * b.x; }
V2 sub(V2 a, V2 b) { return {a.x - b.x, a.y - b.y}; }

// One wall's frame: start a, unit direction, inner normal (into the room), length.
struct WallFrame {
  V2 a, dir, n;
  double L;
  V3 at(double u, double w, double z) const {  // w: depth behind the inner face (outward)
    return {a.x + dir.x * u - n.x * w, a.y + dir.y * u - n.y * w, z};
  }
  double yaw() const { return std::atan2(dir.y, dir.x); }
};
WallFrame wall_frame(const RoomSpec& r, std::size_t k) {
  V2 a = r.polygon[k], b = r.polygon[(k + 1) % r.polygon.size()];
  WallFrame f;
  f.a = a;
  f.L = std::hypot(b.x - a.x, b.y - a.y);
  f.dir = {(b.x - a.x) / f.L, (b.y - a.y) / f.L};
  f.n = {-f.dir.y, f.dir.x};
  return f;
}
// A box in the wall's frame: u, w (depth), z ranges.
Solid wall_box(const WallFrame& f, double u0, double u1, double w0, double w1, double z0, double z1, std::uint8_t label,
               std::int32_t inst) {
  return oriented_box(f.at((u0 + u1) / 2, (w0 + w1) / 2, (z0 + z1) / 2), {(u1 - u0) / 2, (w1 - w0) / 2, (z1 - z0) / 2},
                      f.yaw(), label, inst);
}
}  // namespace

void build_solids(const SceneSpec& spec, Scene& scene) {
  const double slab = 0.25;
  int inst = 1;
  // Slabs per room, over its bounding box and its walls (not beyond: no ceiling outside the
  // building to be seen through a window); rooms may differ in ceiling height.
  for (const auto& r : spec.rooms) {
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9, t = 0;
    for (const auto& p : r.polygon) x0 = std::min(x0, p.x), y0 = std::min(y0, p.y), x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
    for (double w : r.thickness) t = std::max(t, w);
    Solid f = box({x0 - t, y0 - t, r.floor_z - slab}, {x1 + t, y1 + t, r.floor_z}, floor_, inst++);
    Solid c = box({x0 - t, y0 - t, r.ceiling_z}, {x1 + t, y1 + t, r.ceiling_z + slab}, ceiling, inst++);
    f.room = c.room = -2;  // relabeled outside where no room lies above/below
    scene.solids.push_back(f);
    scene.solids.push_back(c);
  }
  for (const auto& r : spec.rooms) {
    const std::size_t n = r.polygon.size();
    for (std::size_t k = 0; k < n; ++k) {
      const WallFrame f = wall_frame(r, k);
      const double t = r.thickness[k];
      V2 prev = r.polygon[(k + n - 1) % n], a = r.polygon[k], b = r.polygon[(k + 1) % n], next = r.polygon[(k + 2) % n];
      // Extend past convex corners to close them, by the thickness of the wall met there (its
      // own would poke a 25 cm outer wall 19 cm past a 6 cm one, into the next room: a
      // column in an office corner the truth does not have, storey seeds 5003, 5006); never
      // at reflex corners (that would enter the room).
      const double e0 = cross2(sub(a, prev), sub(b, a)) > 0 ? r.thickness[(k + n - 1) % n] : 0,
                   e1 = cross2(sub(b, a), sub(next, b)) > 0 ? r.thickness[(k + 1) % n] : 0;
      const double z0 = r.floor_z - slab, z1 = r.ceiling_z + slab;
      const std::int32_t wi = 100 + static_cast<std::int32_t>(k) + 100 * (&r - spec.rooms.data());
      auto ops = r.openings[k];
      std::sort(ops.begin(), ops.end(), [](auto& p, auto& q) { return p.u0 < q.u0; });
      double cur = -e0;
      for (const auto& o : ops) {
        const double u0 = o.u0, u1 = o.u0 + o.width, s0 = r.floor_z + o.sill, s1 = s0 + o.height;
        if (u0 > cur) scene.solids.push_back(wall_box(f, cur, u0, 0, t, z0, z1, wall, wi));
        if (o.sill > 0) scene.solids.push_back(wall_box(f, u0, u1, 0, t, z0, s0, wall, wi));
        scene.solids.push_back(wall_box(f, u0, u1, 0, t, s1, z1, wall, wi));
        cur = u1;
        const std::int32_t oi = inst++;
        if (o.kind == "window") {
          // The frame recessed past the occupancy distance; a returning pane sits in the frame.
          const double fw = 0.05, w0 = o.pane > 0 ? std::max(0.02, o.pane - 0.03) : 0.12, w1 = o.pane > 0 ? o.pane + 0.03 : 0.18;
          if (o.pane > 0) scene.solids.push_back(wall_box(f, u0 + fw, u1 - fw, o.pane, o.pane + 0.008, s0 + fw, s1 - fw, window_frame, oi));
          scene.solids.push_back(wall_box(f, u0, u0 + fw, w0, w1, s0, s1, window_frame, oi));
          scene.solids.push_back(wall_box(f, u1 - fw, u1, w0, w1, s0, s1, window_frame, oi));
          scene.solids.push_back(wall_box(f, u0, u1, w0, w1, s0, s0 + fw, window_frame, oi));
          scene.solids.push_back(wall_box(f, u0, u1, w0, w1, s1 - fw, s1, window_frame, oi));
          scene.solids.push_back(wall_box(f, u0 - 0.05, u1 + 0.05, -0.06, 0.1, s0 - 0.03, s0, window_frame, oi));  // sill ledge
          const double mid = (u0 + u1) / 2;
          if (o.mullion) scene.solids.push_back(wall_box(f, mid - 0.03, mid + 0.03, 0.02, 0.08, s0, s1, window_frame, oi));
          if (o.fan) scene.solids.push_back(wall_box(f, mid - 0.2, mid + 0.2, 0.02, 0.12, s0 + 0.05, s0 + 0.45, clutter, inst++));
        } else if (!o.open) {
          scene.solids.push_back(wall_box(f, u0, u1, 0.04, 0.08, s0, s1, door, oi));  // leaf a few cm behind the plane
        } else {
          if (o.leaf && spec.leaves_inward) scene.solids.push_back(wall_box(f, u1 - 0.04, u1, -o.width, 0, s0, s1, door, oi));
          else if (o.leaf) scene.solids.push_back(wall_box(f, u1 - 0.04, u1, t, t + o.width, s0, s1, door, oi));  // leaf swung outward
          if (o.corridor) scene.solids.push_back(wall_box(f, u0 - 2.5, u1 + 2.5, t + 1.8, t + 2.0, z0, z1, outside, inst++));
        }
      }
      if (f.L + e1 > cur) scene.solids.push_back(wall_box(f, cur, f.L + e1, 0, t, z0, z1, wall, wi));
    }
  }
  for (const auto& s : spec.extra) scene.solids.push_back(s);
  scene.build();
}

}  // namespace synth

namespace {

std::uint64_t mix(std::uint64_t a, std::uint64_t b) {
  std::uint64_t x = a * 0x9e3779b97f4a7c15ull ^ (b + 0x632be59bd9b4e019ull + (a << 6) + (a >> 2));
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

V3 direction(double az, double el) { return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)}; }

int label_at(const Scene& sc, const SceneSpec& spec, const Hit& h, const V3& p) {
  const Solid& s = sc.solids[h.solid];
  if (s.room == -2) {
    for (const auto& r : spec.rooms)
      if (inside_polygon(r.polygon, p[0], p[1])) return s.label;
    return outside;
  }
  return s.label;
}

struct ScanOut {
  std::vector<float> xyz;
  std::vector<std::uint8_t> label;
  std::vector<std::int32_t> instance;
  std::vector<float> intensity;
  std::vector<std::int32_t> row;  // e57: the ray's row (column is the ScanOut's index)
};

// Casts every ray of one scan; columns split over threads, each column with its own RNG
// so the result does not depend on the thread count.
PointCloud scan(const Scene& sc, const SceneSpec& spec, const V3& o, const SynthOptions& opt, double step, std::uint64_t seed,
                bool grid, int* rows_out) {
  const double d2r = M_PI / 180;
  const int ncol = static_cast<int>(std::lround(360.0 / step));
  const int nrow = static_cast<int>(std::floor((opt.fov_max_deg - opt.fov_min_deg) / step + 1e-9)) + 1;
  std::vector<ScanOut> cols(ncol);
  if (rows_out) *rows_out = nrow;
  static const float refl[] = {0.45f, 0.8f, 0.7f, 0.55f, 0.35f, 0.5f, 0.3f};
  auto work = [&](int c0, int c1) {
    for (int c = c0; c < c1; ++c) {
      std::mt19937_64 rng(mix(seed, static_cast<std::uint64_t>(c)));
      std::normal_distribution<double> noise(0, opt.noise_sigma);
      std::normal_distribution<float> inoise(0, 0.02f);
      ScanOut& out = cols[c];
      const double az = c * step * d2r;
      for (int r = 0; r < nrow; ++r) {
        const V3 d = direction(az, (opt.fov_min_deg + r * step) * d2r);
        Hit h = sc.cast(o, d, 1e-4, opt.max_range);
        const double e = opt.noise_sigma > 0 ? noise(rng) : 0;  // drawn for every ray: misses keep the stream aligned
        const float in = opt.intensity ? inoise(rng) : 0.f;
        if (h.solid < 0) continue;  // glass, sky, out of range
        const V3 p = o + d * (h.t + e);
        const int lab = label_at(sc, spec, h, o + d * h.t);
        out.xyz.insert(out.xyz.end(), {static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2])});
        out.label.push_back(static_cast<std::uint8_t>(lab));
        out.instance.push_back(sc.solids[h.solid].instance);
        if (opt.intensity) out.intensity.push_back(std::clamp(refl[lab] * static_cast<float>(std::exp(-h.t / 40)) + in, 0.f, 1.f));
        if (grid) out.row.push_back(r);
      }
    }
  };
  const int nt = std::max(1u, std::min(8u, std::thread::hardware_concurrency()));
  std::vector<std::thread> th;
  for (int t = 0; t < nt; ++t) th.emplace_back(work, ncol * t / nt, ncol * (t + 1) / nt);
  for (auto& t : th) t.join();
  std::size_t n = 0;
  for (auto& c : cols) n += c.label.size();
  PointCloud cloud;
  cloud.set_offset({0, 0, 0});
  cloud.reserve(n);
  Attribute& lab = cloud.attribute("label");
  Attribute& ins = cloud.attribute("instance");
  Attribute* inten = opt.intensity ? &cloud.attribute("intensity") : nullptr;
  Attribute* row = grid ? &cloud.attribute("row_index") : nullptr;
  Attribute* column = grid ? &cloud.attribute("column_index") : nullptr;
  lab.data.reserve(n), ins.data.reserve(n);
  for (std::size_t ci = 0; ci < cols.size(); ++ci) {
    auto& c = cols[ci];
    for (std::size_t i = 0; i < c.label.size(); ++i) {
      cloud.add_world(c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]);
      lab.data.push_back(c.label[i]);
      ins.data.push_back(static_cast<float>(c.instance[i]));
      if (inten) inten->data.push_back(c.intensity[i]);
      if (row) row->data.push_back(static_cast<float>(c.row[i])), column->data.push_back(static_cast<float>(ci));
    }
    c = ScanOut();
  }
  cloud.origin = Vec3d{o[0], o[1], o[2]};
  return cloud;
}

enum Vis : std::uint8_t { none = 0, occupied = 1, occluded = 2, empty = 3 };

struct Surface {
  std::string id, kind;
  V3 origin, u, v, normal;  // grid frame; normal into the room
  int width = 0, height = 0;
  std::vector<V2> polygon;  // floor/ceiling: cells outside are `none`
  std::vector<Image<std::uint8_t>> per_scan;
};

V3 cell_centre(const Surface& s, int col, int row, double cell) {
  return s.origin + s.u * ((col + 0.5) * cell) + s.v * ((s.height - row - 0.5) * cell);
}

// The pipeline's rule, evaluated exactly: a ray from the scanner to the cell centre that
// meets something more than d before the surface is occluded; one that meets something
// within d of it (either side) sees the surface (occupied); one that meets nothing is empty.
Vis visibility(const Scene& sc, const V3& o, const V3& p, const V3& n, const SynthOptions& opt) {
  V3 d = p - o;
  const double T = std::sqrt(dot(d, d));
  d = d * (1.0 / T);
  const double el = std::asin(std::clamp(d[2], -1.0, 1.0)) * 180 / M_PI;
  if (el < opt.fov_min_deg || el > opt.fov_max_deg || T > opt.max_range) return occluded;  // never measured
  const double c = std::fabs(dot(d, n));
  if (c < 1e-3) return occluded;
  const double dd = opt.distance / c;
  Hit h = sc.cast(o, d, 1e-4, T + dd);
  if (h.solid < 0) return empty;
  return h.t < T - dd ? occluded : occupied;
}

double edge_distance(const std::vector<V2>& poly, double x, double y) {
  double best = 1e300;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const double ex = poly[i].x - poly[j].x, ey = poly[i].y - poly[j].y;
    const double t = std::clamp(((x - poly[j].x) * ex + (y - poly[j].y) * ey) / std::max(ex * ex + ey * ey, 1e-12), 0.0, 1.0);
    best = std::min(best, std::hypot(poly[j].x + t * ex - x, poly[j].y + t * ey - y));
  }
  return best;
}

// A mapping system's deliverable from the scans: the points within crop_margin of a room
// (walls, reveals and recessed panes stay; what was seen through openings goes), then one
// point per `spacing` cube, the one nearest the cube's centre (a measured point, with its
// label), in the order of the input.
PointCloud merge_crop_resample(const std::vector<PointCloud>& scans, const SceneSpec& spec, const SynthOptions& opt) {
  const double m = opt.crop_margin, sp = opt.spacing;
  std::unordered_map<std::uint64_t, std::pair<double, std::pair<std::size_t, std::size_t>>> best;
  auto key = [](std::int64_t i, std::int64_t j, std::int64_t k) {
    return (static_cast<std::uint64_t>(i + (1 << 20)) << 42) | (static_cast<std::uint64_t>(j + (1 << 20)) << 21) | static_cast<std::uint64_t>(k + (1 << 20));
  };
  for (std::size_t c = 0; c < scans.size(); ++c)
    for (std::size_t i = 0; i < scans[c].size(); ++i) {
      const Vec3d p = scans[c].world(i);
      bool keep = false;
      for (const auto& r : spec.rooms) {
        if (p[2] < r.floor_z - m || p[2] > r.ceiling_z + m) continue;
        if (inside_polygon(r.polygon, p[0], p[1]) || edge_distance(r.polygon, p[0], p[1]) <= m) {
          keep = true;
          break;
        }
      }
      if (!keep) continue;
      const double fx = std::floor(p[0] / sp), fy = std::floor(p[1] / sp), fz = std::floor(p[2] / sp);
      const double d = std::hypot(p[0] - (fx + 0.5) * sp, p[1] - (fy + 0.5) * sp, p[2] - (fz + 0.5) * sp);
      auto [it, fresh] = best.try_emplace(key(static_cast<std::int64_t>(fx), static_cast<std::int64_t>(fy), static_cast<std::int64_t>(fz)),
                                          d, std::make_pair(c, i));
      if (!fresh && d < it->second.first) it->second = {d, {c, i}};
    }
  std::vector<std::pair<std::size_t, std::size_t>> picks;
  picks.reserve(best.size());
  for (auto& [k, v] : best) picks.push_back(v.second);
  std::sort(picks.begin(), picks.end());
  PointCloud out;
  out.set_offset({0, 0, 0});
  out.reserve(picks.size());
  Attribute& lab = out.attribute("label");
  Attribute& ins = out.attribute("instance");
  const bool inten = scans.empty() ? false : scans[0].find("intensity") != nullptr;
  Attribute* it = inten ? &out.attribute("intensity") : nullptr;
  for (auto [c, i] : picks) {
    const Vec3d p = scans[c].world(i);
    out.add_world(p[0], p[1], p[2]);
    lab.data.push_back(scans[c].find("label")->data[i]);
    ins.data.push_back(scans[c].find("instance")->data[i]);
    if (it) it->data.push_back(scans[c].find("intensity")->data[i]);
  }
  return out;  // no origin: nobody knows where the sensor stood
}

}  // namespace

SynthSummary run_synth(const SynthOptions& opt, const std::string& dir) {
  opt.check();
  const double t0 = now_seconds();
  std::mt19937_64 rng(mix(opt.seed, 0x5eed));
  SceneSpec spec = make_preset(opt.preset, rng, opt.rooms);
  if (opt.doors_to_ceiling)
    for (auto& r : spec.rooms)
      for (auto& wall_ops : r.openings)
        for (auto& o : wall_ops)
          if (o.kind == "door") o.height = r.ceiling_z - r.floor_z;
  if (opt.merged) {
    // Panes from their own stream: the scene itself stays the one the seed gives unmerged.
    std::mt19937_64 prng(mix(opt.seed, 0x9a9e));
    std::uniform_real_distribution<double> depth(0.05, 0.20);
    for (auto& r : spec.rooms)
      for (auto& wall_ops : r.openings)
        for (auto& o : wall_ops)
          if (o.kind == "window") o.pane = depth(prng);
    spec.leaves_inward = true;
  }
  const double step = opt.step_deg > 0 ? opt.step_deg : (opt.preset == "large" ? 0.05 : opt.preset == "storey" ? 0.15 : 0.2);
  Scene sc;
  build_solids(spec, sc);
  fs::create_directories(fs::path(dir) / "truth");

  // Surfaces of the truth with their grids.
  std::vector<Surface> surfaces;
  json rooms = json::array();
  int opening_no = 0;
  for (const auto& r : spec.rooms) {
    json jr = {{"id", r.id}, {"floor_z", r.floor_z}, {"ceiling_z", r.ceiling_z}, {"polygon", json::array()}, {"walls", json::array()}};
    for (auto& p : r.polygon) jr["polygon"].push_back({p.x, p.y});
    const double H = r.ceiling_z - r.floor_z;
    for (std::size_t k = 0; k < r.polygon.size(); ++k) {
      V2 a = r.polygon[k], b = r.polygon[(k + 1) % r.polygon.size()];
      const double L = std::hypot(b.x - a.x, b.y - a.y);
      V3 dir{(b.x - a.x) / L, (b.y - a.y) / L, 0}, n{-dir[1], dir[0], 0};
      Surface s;
      s.id = r.id + ".W" + std::to_string(k + 1);
      s.kind = "wall";
      s.origin = {a.x, a.y, r.floor_z};
      s.u = dir, s.v = {0, 0, 1}, s.normal = n;
      s.width = static_cast<int>(std::lround(L / opt.cell)), s.height = static_cast<int>(std::lround(H / opt.cell));
      auto corner = [&](double u, double z) { return json::array({a.x + dir[0] * u, a.y + dir[1] * u, z}); };
      json jw = {{"id", s.id},
                 {"plane", {{"normal", {n[0], n[1], 0.0}}, {"d", -(n[0] * a.x + n[1] * a.y)}}},
                 {"corners", {corner(0, r.floor_z), corner(0, r.ceiling_z), corner(L, r.ceiling_z), corner(L, r.floor_z)}},
                 {"length", L}, {"height", H}, {"thickness", r.thickness[k]}, {"openings", json::array()}};
      for (const auto& o : r.openings[k]) {
        const double u1 = o.u0 + o.width, z0 = r.floor_z + o.sill, z1 = z0 + o.height;
        json jo = {{"id", "O" + std::to_string(++opening_no)}, {"kind", o.kind},
                   {"corners", {corner(o.u0, z0), corner(o.u0, z1), corner(u1, z1), corner(u1, z0)}},
                   {"width", o.width}, {"height", o.height}, {"sill", o.sill},
                   {"rect", {{"u0", o.u0}, {"u1", u1}, {"v0", o.sill}, {"v1", o.sill + o.height}}}};
        if (o.kind == "door") jo["open"] = o.open;
        if (o.kind == "window") jo["mullion"] = o.mullion, jo["fan"] = o.fan;
        if (o.pane > 0) jo["pane_depth"] = o.pane;
        jw["openings"].push_back(jo);
      }
      jr["walls"].push_back(jw);
      surfaces.push_back(s);
    }
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (auto& p : r.polygon) x0 = std::min(x0, p.x), y0 = std::min(y0, p.y), x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
    for (const char* kind : {"floor", "ceiling"}) {
      Surface s;
      const bool fl = kind[0] == 'f';
      s.id = r.id + (fl ? ".F" : ".C");
      s.kind = kind;
      s.origin = {x0, y0, fl ? r.floor_z : r.ceiling_z};
      s.u = {1, 0, 0}, s.v = {0, 1, 0}, s.normal = {0, 0, fl ? 1.0 : -1.0};
      s.width = static_cast<int>(std::lround((x1 - x0) / opt.cell)), s.height = static_cast<int>(std::lround((y1 - y0) / opt.cell));
      s.polygon = r.polygon;
      jr[kind] = {{"id", s.id}, {"plane", {{"normal", {0.0, 0.0, fl ? 1.0 : -1.0}}, {"d", fl ? -r.floor_z : r.ceiling_z}}}};
      surfaces.push_back(s);
    }
    rooms.push_back(jr);
  }

  SynthSummary sum;
  json scans = json::array(), manifest_scans = json::array();
  const bool e57 = opt.format == "e57";
  std::vector<PointCloud> e57_clouds;
  std::vector<io::E57WriteScan> e57_scans;
  std::vector<PointCloud> merged_clouds;
  for (std::size_t k = 0; k < spec.scans.size(); ++k) {
    const V3& o = spec.scans[k];
    char name[32];
    std::snprintf(name, sizeof name, "scan_%03zu.ply", k);
    int rows = 0;
    PointCloud cloud = scan(sc, spec, o, opt, step, mix(opt.seed, 1000 + k), e57, &rows);
    sum.points_per_scan.push_back(cloud.size());
    sum.points_total += cloud.size();
    if (e57) {
      // Each scan gets its own heading, as a scanner set up anew would have.
      const double yaw = 0.5 * static_cast<double>(k);
      io::E57WriteScan w;
      w.name = "scan_" + std::to_string(k);
      w.quat_wxyz = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
      w.translation = {o[0], o[1], o[2]};
      w.grid_rows = rows;
      e57_scans.push_back(w);
      e57_clouds.push_back(std::move(cloud));
      scans.push_back({{"file", "scans.e57"}, {"scan", k}, {"origin", {o[0], o[1], o[2]}}, {"points", sum.points_per_scan.back()}});
    } else if (opt.merged) {
      scans.push_back({{"file", "merged.ply"}, {"origin", {o[0], o[1], o[2]}}, {"points", cloud.size()}});
      merged_clouds.push_back(std::move(cloud));
    } else {
      io::write_ply((fs::path(dir) / name).string(), cloud);
      scans.push_back({{"file", name}, {"origin", {o[0], o[1], o[2]}}, {"points", cloud.size()}});
      manifest_scans.push_back({{"file", name}, {"origin", {o[0], o[1], o[2]}}});
    }
    // Truth visibility of every surface cell from this scanner.
    for (auto& s : surfaces) {
      Image<std::uint8_t> img(s.width, s.height, none);
      auto rows = [&](int r0, int r1) {
        for (int row = r0; row < r1; ++row)
          for (int col = 0; col < s.width; ++col) {
            V3 p = cell_centre(s, col, row, opt.cell);
            if (!s.polygon.empty() && !inside_polygon(s.polygon, p[0], p[1])) continue;
            img.at(col, row) = visibility(sc, o, p, s.normal, opt);
          }
      };
      std::thread th(rows, 0, s.height / 2);
      rows(s.height / 2, s.height);
      th.join();
      s.per_scan.push_back(std::move(img));
    }
  }
  if (e57) {
    for (std::size_t k = 0; k < e57_scans.size(); ++k) e57_scans[k].cloud = &e57_clouds[k];
    io::write_e57((fs::path(dir) / "scans.e57").string(), e57_scans);
    e57_clouds.clear();
    manifest_scans.push_back({{"file", "scans.e57"}});  // every scan, each with its pose
  }
  json merged_info;
  if (opt.merged) {
    PointCloud m = merge_crop_resample(merged_clouds, spec, opt);
    merged_clouds.clear();
    io::write_ply((fs::path(dir) / "merged.ply").string(), m);
    manifest_scans.push_back({{"file", "merged.ply"}});  // no origin
    merged_info = {{"file", "merged.ply"}, {"points", m.size()}, {"spacing", opt.spacing}, {"crop_margin", opt.crop_margin}};
    sum.points_per_scan = {m.size()};
    sum.points_total = m.size();
  }
  json jsurf = json::array();
  for (auto& s : surfaces) {
    Image<std::uint8_t> merged(s.width, s.height, none);
    json per = json::array();
    for (std::size_t k = 0; k < s.per_scan.size(); ++k) {
      const auto& img = s.per_scan[k];
      for (std::size_t i = 0; i < img.data.size(); ++i) {
        std::uint8_t v = img.data[i], &m = merged.data[i];
        if (v == occupied || (v == empty && m != occupied) || (v == occluded && m == none)) m = v;
      }
      std::string f = "truth/" + s.id + "_s" + std::to_string(k) + ".png";
      write_png((fs::path(dir) / f).string(), img);
      per.push_back(f);
    }
    std::string f = "truth/" + s.id + ".png";
    write_png((fs::path(dir) / f).string(), merged);
    std::size_t cnt[4] = {0, 0, 0, 0};
    for (auto v : merged.data) ++cnt[v];
    const double tot = static_cast<double>(cnt[1] + cnt[2] + cnt[3]);
    jsurf.push_back({{"id", s.id}, {"kind", s.kind},
                     {"grid", {{"origin", s.origin}, {"u", s.u}, {"v", s.v}, {"cell", opt.cell}, {"width", s.width}, {"height", s.height}}},
                     {"visibility", f}, {"visibility_per_scan", per},
                     {"fractions", {{"occupied", cnt[1] / tot}, {"occluded", cnt[2] / tot}, {"empty", cnt[3] / tot}}}});
  }
  json truth = {{"schema", "roomtrace.truth/1"}, {"units", "m"}, {"preset", opt.preset}, {"seed", opt.seed}, {"step_deg", step},
                {"noise_sigma", opt.noise_sigma},
                {"scanner", {{"fov_min_deg", opt.fov_min_deg}, {"fov_max_deg", opt.fov_max_deg}, {"max_range", opt.max_range}}},
                {"label_names", {"floor", "ceiling", "wall", "window_frame", "door", "clutter", "outside"}},
                {"visibility", {{"cell", opt.cell}, {"distance", opt.distance},
                                {"values", {{"0", "not part of the surface"}, {"1", "occupied"}, {"2", "occluded"}, {"3", "empty"}}},
                                {"pixel", "column i, row r (row 0 at the top): origin + (i + 0.5) cell u + (height - r - 0.5) cell v"}}},
                {"rooms", rooms}, {"surfaces", jsurf}, {"scans", scans}};
  if (opt.merged) truth["merged"] = merged_info;  // "scans": where the generator's scanners stood; the cloud has no origins
  write_text_atomic((fs::path(dir) / "truth.json").string(), truth.dump(1) + "\n");
  json manifest = {{"units", "m"}, {"scans", manifest_scans}};
  write_text_atomic((fs::path(dir) / "scans.json").string(), manifest.dump(2) + "\n");
  sum.seconds = now_seconds() - t0;
  return sum;
}

}  // namespace roomtrace
