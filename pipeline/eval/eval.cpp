// Matching is one-to-one and greedy: all (truth, model) pairs of one kind that pass the angle
// and offset gates are sorted by offset and taken in that order, skipping used surfaces.
// Openings are matched the same way on matched wall pairs, by IoU in the truth wall's plane.
#include "pipeline/eval/eval.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <set>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "pipeline/core/error.hpp"
#include "pipeline/core/json_schema.hpp"
#include "pipeline/core/labels.hpp"
#include "pipeline/imageio/png.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace {
using nlohmann::json;
using Eigen::Vector2d;
using Eigen::Vector3d;
namespace fs = std::filesystem;

void EvalOptions::check() const {
  auto bad = [](const char* f, double v, const char* rule) {
    throw OptionError(std::string("EvalOptions.") + f + " = " + std::to_string(v) + ": " + rule);
  };
  if (!(match_angle_deg > 0 && match_angle_deg < 90)) bad("match_angle_deg", match_angle_deg, "must be within (0, 90)");
  if (!(match_offset > 0)) bad("match_offset", match_offset, "must be positive");
  if (!(buffer > 0)) bad("buffer", buffer, "must be positive");
  if (!(sample > 0.001)) bad("sample", sample, "must be above 1 mm");
  if (!(opening_iou > 0 && opening_iou <= 1)) bad("opening_iou", opening_iou, "must be within (0, 1]");
}

namespace {

Vector3d v3(const json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

// A planar polygon with its own 2D frame (for point distances, sampling and projection).
struct Poly {
  std::string id, kind;
  Vector3d n;  // unit
  double d = 0;
  std::vector<Vector3d> pts;
  Vector3d o, ax, ay;  // frame: o + x ax + y ay
  std::vector<Vector2d> p2;
  json openings = json::array();
  const json* grid = nullptr;
  std::string labels_image;
  Vector3d centroid() const {
    Vector3d c = Vector3d::Zero();
    for (auto& p : pts) c += p;
    return c / static_cast<double>(pts.size());
  }
  void frame() {
    o = pts[0];
    ax = Vector3d::Zero();
    for (std::size_t i = 1; i < pts.size() && ax.norm() < 1e-9; ++i) ax = (pts[i] - o) - n * n.dot(pts[i] - o);
    ax.normalize();
    ay = n.cross(ax);
    p2.clear();
    for (auto& p : pts) p2.emplace_back((p - o).dot(ax), (p - o).dot(ay));
  }
  bool inside2(const Vector2d& q) const {
    bool in = false;
    for (std::size_t i = 0, j = p2.size() - 1; i < p2.size(); j = i++)
      if ((p2[i].y() > q.y()) != (p2[j].y() > q.y()) &&
          q.x() < (p2[j].x() - p2[i].x()) * (q.y() - p2[i].y()) / (p2[j].y() - p2[i].y()) + p2[i].x())
        in = !in;
    return in;
  }
  double distance(const Vector3d& p) const {
    const double h = n.dot(p) + d;
    Vector2d q((p - o).dot(ax), (p - o).dot(ay));
    if (inside2(q)) return std::fabs(h);
    double best = 1e300;
    for (std::size_t i = 0, j = p2.size() - 1; i < p2.size(); j = i++) {
      Vector2d a = p2[j], b = p2[i], ab = b - a;
      double t = std::clamp((q - a).dot(ab) / std::max(1e-12, ab.squaredNorm()), 0.0, 1.0);
      best = std::min(best, (q - (a + t * ab)).squaredNorm());
    }
    return std::sqrt(best + h * h);
  }
  std::vector<Vector3d> samples(double step) const {
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (auto& q : p2) x0 = std::min(x0, q.x()), x1 = std::max(x1, q.x()), y0 = std::min(y0, q.y()), y1 = std::max(y1, q.y());
    // A broken model (a corner kilometres away) must not make the judge hang: at most ~1 M samples.
    step = std::max(step, std::sqrt((x1 - x0) * (y1 - y0) / 1e6));
    std::vector<Vector3d> s;
    for (double y = y0 + step / 2; y < y1; y += step)
      for (double x = x0 + step / 2; x < x1; x += step)
        if (inside2({x, y})) s.push_back(o + x * ax + y * ay);
    return s;
  }
};

Poly make_poly(const std::string& id, const std::string& kind, const json& plane, const std::vector<Vector3d>& pts) {
  Poly p;
  p.id = id, p.kind = kind;
  p.n = v3(plane["normal"]);
  const double len = p.n.norm();
  if (!(len > 1e-9)) throw InputError("surface " + id + ": plane.normal is zero");
  p.n /= len;
  p.d = plane["d"].get<double>() / len;
  p.pts = pts;
  if (pts.size() < 3) throw InputError("surface " + id + ": fewer than 3 corners");
  p.frame();
  return p;
}

std::vector<Poly> truth_surfaces(const json& t) {
  std::vector<Poly> out;
  for (const auto& r : t["rooms"]) {
    for (const auto& w : r["walls"]) {
      std::vector<Vector3d> c;
      for (auto& q : w["corners"]) c.push_back(v3(q));
      Poly p = make_poly(w["id"], "wall", w["plane"], c);
      p.openings = w["openings"];
      out.push_back(p);
    }
    for (const char* kind : {"floor", "ceiling"}) {
      const double z = r[std::string(kind) + "_z"].get<double>();
      std::vector<Vector3d> c;
      for (auto& q : r["polygon"]) c.emplace_back(q[0].get<double>(), q[1].get<double>(), z);
      if (kind[0] == 'c') std::reverse(c.begin(), c.end());  // counter-clockwise seen from inside (below)
      json plane = {{"normal", {0.0, 0.0, kind[0] == 'f' ? 1.0 : -1.0}}, {"d", kind[0] == 'f' ? -z : z}};
      std::string id = r.contains(kind) && r[kind].contains("id") ? r[kind]["id"].get<std::string>() : r["id"].get<std::string>() + "." + kind;
      out.push_back(make_poly(id, kind, plane, c));
    }
  }
  return out;
}

std::vector<Poly> model_surfaces(const json& m) {
  std::vector<Poly> out;
  for (const auto& r : m["rooms"])
    for (const auto& s : r["surfaces"]) {
      std::vector<Vector3d> c;
      for (auto& q : s["corners"]) c.push_back(v3(q));
      Poly p = make_poly(s["id"], s["kind"], s["plane"], c);
      if (s.contains("openings")) p.openings = s["openings"];
      if (s.contains("grid")) p.grid = &s["grid"];
      if (s.contains("labels_image")) p.labels_image = s["labels_image"];
      out.push_back(p);
    }
  return out;
}

json load(const std::string& path, const char* schema) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw InputError(path + ": invalid JSON: " + e.what());
  }
  if (std::string err = validate_json(builtin_schema(schema), j); !err.empty()) throw InputError(path + ": " + err);
  return j;
}

struct Match {
  int t, m;
  double offset, angle;
};

std::vector<Match> match_surfaces(const std::vector<Poly>& T, const std::vector<Poly>& M, const EvalOptions& opt) {
  std::vector<Match> cand;
  for (int i = 0; i < static_cast<int>(T.size()); ++i)
    for (int j = 0; j < static_cast<int>(M.size()); ++j) {
      if (T[i].kind != M[j].kind) continue;
      const double ang = std::acos(std::clamp(std::fabs(T[i].n.dot(M[j].n)), 0.0, 1.0)) * 180 / M_PI;
      const double off = std::fabs(M[j].n.dot(T[i].centroid()) + M[j].d);
      if (ang > opt.match_angle_deg || off > opt.match_offset) continue;
      // The two must overlap in the truth surface's plane.
      double tx0 = 1e300, tx1 = -1e300, mx0 = 1e300, mx1 = -1e300, ty0 = 1e300, ty1 = -1e300, my0 = 1e300, my1 = -1e300;
      for (auto& q : T[i].p2) tx0 = std::min(tx0, q.x()), tx1 = std::max(tx1, q.x()), ty0 = std::min(ty0, q.y()), ty1 = std::max(ty1, q.y());
      for (auto& p : M[j].pts) {
        double x = (p - T[i].o).dot(T[i].ax), y = (p - T[i].o).dot(T[i].ay);
        mx0 = std::min(mx0, x), mx1 = std::max(mx1, x), my0 = std::min(my0, y), my1 = std::max(my1, y);
      }
      if (std::min(tx1, mx1) - std::max(tx0, mx0) <= 0 || std::min(ty1, my1) - std::max(ty0, my0) <= 0) continue;
      cand.push_back({i, j, off, ang});
    }
  std::sort(cand.begin(), cand.end(), [](const Match& a, const Match& b) { return a.offset < b.offset; });
  std::vector<bool> ut(T.size()), um(M.size());
  std::vector<Match> out;
  for (const auto& c : cand)
    if (!ut[c.t] && !um[c.m]) ut[c.t] = um[c.m] = true, out.push_back(c);
  return out;
}

struct Rect {
  double u0, u1, v0, v1;
  double area() const { return std::max(0.0, u1 - u0) * std::max(0.0, v1 - v0); }
};
Rect rect_in(const Poly& wall, const json& corners) {
  Rect r{1e300, -1e300, 1e300, -1e300};
  for (auto& c : corners) {
    Vector3d p = v3(c);
    double u = (p - wall.o).dot(wall.ax), v = (p - wall.o).dot(wall.ay);
    r.u0 = std::min(r.u0, u), r.u1 = std::max(r.u1, u), r.v0 = std::min(r.v0, v), r.v1 = std::max(r.v1, v);
  }
  return r;
}
double iou(const Rect& a, const Rect& b) {
  Rect i{std::max(a.u0, b.u0), std::min(a.u1, b.u1), std::max(a.v0, b.v0), std::min(a.v1, b.v1)};
  double inter = i.area();
  return inter / std::max(1e-12, a.area() + b.area() - inter);
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Rooms: matched one-to-one by plan IoU (rasterized at 5 cm over the pair's common box),
// best pairs first; the door graph of each side as room pairs (truth: a door on two rooms'
// walls within 0.5 m of each other joins them, else it leads outside).
using Poly2 = std::vector<std::array<double, 2>>;
Poly2 poly2(const json& j) {
  Poly2 p;
  for (auto& q : j) p.push_back({q[0].get<double>(), q[1].get<double>()});
  return p;
}
bool inside2(const Poly2& poly, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
    if ((poly[i][1] > y) != (poly[j][1] > y) && x < (poly[j][0] - poly[i][0]) * (y - poly[i][1]) / (poly[j][1] - poly[i][1]) + poly[i][0]) in = !in;
  return in;
}
double plan_iou(const Poly2& a, const Poly2& b) {
  double ax0 = 1e300, ay0 = 1e300, ax1 = -1e300, ay1 = -1e300, bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
  for (auto& q : a) ax0 = std::min(ax0, q[0]), ay0 = std::min(ay0, q[1]), ax1 = std::max(ax1, q[0]), ay1 = std::max(ay1, q[1]);
  for (auto& q : b) bx0 = std::min(bx0, q[0]), by0 = std::min(by0, q[1]), bx1 = std::max(bx1, q[0]), by1 = std::max(by1, q[1]);
  if (std::min(ax1, bx1) <= std::max(ax0, bx0) || std::min(ay1, by1) <= std::max(ay0, by0)) return 0;
  // Both areas and the intersection counted on one raster, so IoU is exactly 1 for equal polygons.
  const double c = 0.05;
  const double x0 = std::min(ax0, bx0), y0 = std::min(ay0, by0), x1 = std::max(ax1, bx1), y1 = std::max(ay1, by1);
  double inter = 0, uni = 0;
  for (double y = y0 + c / 2; y < y1; y += c)
    for (double x = x0 + c / 2; x < x1; x += c) {
      const bool ia = inside2(a, x, y), ib = inside2(b, x, y);
      inter += ia && ib, uni += ia || ib;
    }
  return uni > 0 ? inter / uni : 0;
}
std::string room_of(const std::string& surface_id) { return surface_id.substr(0, surface_id.find('.')); }

json eval_rooms(const json& truth, const json& model, const std::vector<Poly>& T, const std::vector<Poly>& M, const std::vector<Match>& matches) {
  const json& tr = truth["rooms"];
  const json& mr = model["rooms"];
  struct P {
    double iou;
    std::size_t t, m;
  };
  std::vector<P> pairs;
  for (std::size_t i = 0; i < tr.size(); ++i)
    for (std::size_t k = 0; k < mr.size(); ++k) {
      const double v = plan_iou(poly2(tr[i]["polygon"]), poly2(mr[k]["polygon"]));
      if (v >= 0.5) pairs.push_back({v, i, k});
    }
  std::sort(pairs.begin(), pairs.end(), [](auto& a, auto& b) { return a.iou > b.iou; });
  std::vector<int> t2m(tr.size(), -1), m2t(mr.size(), -1);
  std::vector<double> tiou(tr.size(), 0);
  for (auto& p : pairs)
    if (t2m[p.t] < 0 && m2t[p.m] < 0) t2m[p.t] = static_cast<int>(p.m), m2t[p.m] = static_cast<int>(p.t), tiou[p.t] = p.iou;
  json per = json::array();
  int matched = 0, all_walls_right = 0;
  double min_iou = tr.empty() ? 0.0 : 1.0;
  for (std::size_t i = 0; i < tr.size(); ++i) {
    const std::string tid = tr[i]["id"];
    int tw = 0, ok = 0, mw = 0;
    for (auto& p : T) tw += p.kind == "wall" && room_of(p.id) == tid;
    std::string mid;
    if (t2m[i] >= 0) {
      ++matched;
      mid = mr[t2m[i]]["id"];
      for (auto& p : M) mw += p.kind == "wall" && room_of(p.id) == mid;
      for (auto& m : matches)
        if (T[m.t].kind == "wall" && room_of(T[m.t].id) == tid && room_of(M[m.m].id) == mid) ++ok;
    }
    min_iou = std::min(min_iou, tiou[i]);
    all_walls_right += t2m[i] >= 0 && ok == tw && mw == tw;
    per.push_back({{"truth", tid}, {"model", t2m[i] >= 0 ? json(mid) : json(nullptr)}, {"iou", tiou[i]}, {"walls_truth", tw},
                   {"walls_model", mw}, {"walls_matched", ok}});
  }
  // Door graphs as sets of room pairs (truth ids; "outside" for an exterior door).
  std::set<std::pair<std::string, std::string>> tg, mg;
  std::vector<std::pair<std::string, Vector3d>> doors;
  for (auto& r : tr)
    for (auto& w : r["walls"])
      for (auto& o : w["openings"])
        if (o["kind"] == "door") {
          Vector3d c = Vector3d::Zero();
          for (auto& q : o["corners"]) c += v3(q);
          doors.push_back({r["id"].get<std::string>(), c / 4});
        }
  for (std::size_t a = 0; a < doors.size(); ++a) {
    std::string other = "outside";
    for (std::size_t b = 0; b < doors.size(); ++b)
      if (b != a && doors[b].first != doors[a].first && (doors[b].second - doors[a].second).norm() < 0.5) other = doors[b].first;
    tg.insert(std::minmax(doors[a].first, other));
  }
  for (auto& c : model.value("connections", json::array())) {
    auto map = [&](const std::string& id) -> std::string {
      if (id == "outside") return id;
      for (std::size_t k = 0; k < mr.size(); ++k)
        if (mr[k]["id"] == id) return m2t[k] >= 0 ? tr[m2t[k]]["id"].get<std::string>() : "unmatched:" + id;
      return "unknown:" + id;
    };
    mg.insert(std::minmax(map(c["rooms"][0]), map(c["rooms"][1])));
  }
  int door_ok = 0;
  for (auto& e : mg) door_ok += tg.count(e);
  json tge = json::array(), mge = json::array();
  for (auto& e : tg) tge.push_back({e.first, e.second});
  for (auto& e : mg) mge.push_back({e.first, e.second});
  return {{"truth", tr.size()}, {"model", mr.size()}, {"matched", matched}, {"min_iou", min_iou}, {"all_walls_right", all_walls_right},
          {"per_room", per},
          {"doors", {{"truth", tge}, {"model", mge}, {"matched", door_ok}, {"precision", mg.empty() ? 1.0 : double(door_ok) / mg.size()},
                     {"recall", tg.empty() ? 1.0 : double(door_ok) / tg.size()}}}};
}

}  // namespace

json run_eval(const std::string& truth_path, const std::string& model_path, const std::string& reconstructed_ply, const EvalOptions& opt) {
  opt.check();
  const json truth = load(truth_path, "truth");
  const json model = load(model_path, "model");
  const std::vector<Poly> T = truth_surfaces(truth), M = model_surfaces(model);
  const std::vector<Match> matches = match_surfaces(T, M, opt);
  json rep;

  // Surfaces.
  json surf = json::object(), mlist = json::array();
  for (const char* kind : {"floor", "ceiling", "wall"}) {
    int nt = 0, nm = 0, k = 0;
    for (auto& p : T) nt += p.kind == kind;
    for (auto& p : M) nm += p.kind == kind;
    for (auto& m : matches) k += T[m.t].kind == kind;
    surf[kind] = {{"truth", nt}, {"model", nm}, {"matched", k}, {"missed", nt - k}, {"spurious", nm - k}};
  }
  double max_off = 0, max_ang = 0;
  for (auto& m : matches) {
    mlist.push_back({{"truth", T[m.t].id}, {"model", M[m.m].id}, {"kind", T[m.t].kind}, {"offset_cm", 100 * m.offset}, {"angle_deg", m.angle}});
    max_off = std::max(max_off, m.offset), max_ang = std::max(max_ang, m.angle);
  }
  surf["matches"] = mlist;
  surf["max_offset_cm"] = 100 * max_off;
  surf["max_angle_deg"] = max_ang;
  rep["surfaces"] = surf;

  // ISPRS indoor benchmark metrics on walls.
  {
    std::vector<const Poly*> tw, mw;
    for (auto& p : T) if (p.kind == "wall") tw.push_back(&p);
    for (auto& p : M) if (p.kind == "wall") mw.push_back(&p);
    auto dist_to = [](const Vector3d& p, const std::vector<const Poly*>& set) {
      double best = 1e300;
      for (auto* q : set) best = std::min(best, q->distance(p));
      return best;
    };
    std::size_t nt = 0, ct = 0, nm = 0, cm = 0;
    std::vector<double> within;
    for (auto* p : tw)
      for (auto& s : p->samples(opt.sample)) ++nt, ct += dist_to(s, mw) <= opt.buffer;
    for (auto* p : mw)
      for (auto& s : p->samples(opt.sample)) {
        double dd = dist_to(s, tw);
        ++nm;
        if (dd <= opt.buffer) ++cm, within.push_back(dd);
      }
    rep["walls_isprs"] = {{"buffer_m", opt.buffer},
                          {"completeness", nt ? double(ct) / nt : 0.0},
                          {"correctness", nm ? double(cm) / nm : 0.0},
                          {"accuracy_m", median(within)},
                          {"accuracy_note", "median distance of the model samples within the buffer"}};
  }

  // Openings.
  {
    int nt = 0, nm = 0;
    for (auto& p : T) nt += static_cast<int>(p.openings.size());
    for (auto& p : M) nm += static_cast<int>(p.openings.size());
    json olist = json::array();
    double ew = 0, eh = 0, ep = 0;
    int matched = 0, kind_ok = 0, in_empty_walls = 0;
    for (auto& m : matches) {
      const Poly &tw = T[m.t], &mw = M[m.m];
      if (tw.kind != "wall") continue;
      if (tw.openings.empty()) in_empty_walls += static_cast<int>(mw.openings.size());
      struct C { int a, b; double iou; };
      std::vector<C> cand;
      for (int a = 0; a < static_cast<int>(tw.openings.size()); ++a)
        for (int b = 0; b < static_cast<int>(mw.openings.size()); ++b) {
          double x = iou(rect_in(tw, tw.openings[a]["corners"]), rect_in(tw, mw.openings[b]["corners"]));
          if (x >= opt.opening_iou) cand.push_back({a, b, x});
        }
      std::sort(cand.begin(), cand.end(), [](auto& p, auto& q) { return p.iou > q.iou; });
      std::vector<bool> ua(tw.openings.size()), ub(mw.openings.size());
      for (auto& c : cand) {
        if (ua[c.a] || ub[c.b]) continue;
        ua[c.a] = ub[c.b] = true;
        const json &to = tw.openings[c.a], &mo = mw.openings[c.b];
        Rect rt = rect_in(tw, to["corners"]), rm = rect_in(tw, mo["corners"]);
        const double dw = std::fabs(mo["width"].get<double>() - to["width"].get<double>());
        const double dh = std::fabs(mo["height"].get<double>() - to["height"].get<double>());
        const double dp = std::hypot((rt.u0 + rt.u1 - rm.u0 - rm.u1) / 2, (rt.v0 + rt.v1 - rm.v0 - rm.v1) / 2);
        ew += dw, eh += dh, ep += dp, ++matched;
        kind_ok += to["kind"] == mo["kind"];
        olist.push_back({{"truth", to["id"]}, {"model", mo["id"]}, {"iou", c.iou}, {"kind_truth", to["kind"]}, {"kind_model", mo["kind"]},
                         {"width_error_m", dw}, {"height_error_m", dh}, {"position_error_m", dp}});
      }
    }
    rep["openings"] = {{"truth", nt}, {"model", nm}, {"matched", matched},
                       {"precision", nm ? double(matched) / nm : (nt ? 0.0 : 1.0)},
                       {"recall", nt ? double(matched) / nt : 1.0},
                       {"mean_width_error_m", matched ? ew / matched : 0.0},
                       {"mean_height_error_m", matched ? eh / matched : 0.0},
                       {"mean_position_error_m", matched ? ep / matched : 0.0},
                       {"kind_accuracy", matched ? double(kind_ok) / matched : 0.0},
                       {"in_walls_without_openings", in_empty_walls},
                       {"matches", olist}};
  }

  // Occlusion labels: truth visibility cells looked up in the matched model surface's image.
  if (truth.contains("surfaces")) {
    const fs::path tdir = fs::path(truth_path).parent_path(), mdir = fs::path(model_path).parent_path();
    std::size_t conf[4][6] = {};  // truth occupied/occluded/empty (1-3) x model none/occupied/occluded/empty/opening/unobserved
    int surfaces_scored = 0;
    for (const auto& ts : truth["surfaces"]) {
      const Poly* mp = nullptr;
      for (auto& m : matches)
        if (T[m.t].id == ts["id"]) mp = &M[m.m];
      if (!mp || !mp->grid || mp->labels_image.empty()) continue;
      Image<std::uint8_t> vis = read_png_u8((tdir / ts["visibility"].get<std::string>()).string());
      int lw, lh;
      std::vector<std::uint8_t> lab = read_png_rgb((mdir / mp->labels_image).string(), lw, lh);
      const json& tg = ts["grid"];
      const json& mg = *mp->grid;
      const Vector3d to = v3(tg["origin"]), tu = v3(tg["u"]), tv = v3(tg["v"]);
      const Vector3d mo = v3(mg["origin"]), mu = v3(mg["u"]), mv = v3(mg["v"]);
      const double tc = tg["cell"], mc = mg["cell"];
      const int mwid = mg["width"], mhei = mg["height"];
      if (lw != mwid || lh != mhei) throw InputError(mp->labels_image + ": image is " + std::to_string(lw) + "x" + std::to_string(lh) + ", grid says " + std::to_string(mwid) + "x" + std::to_string(mhei));
      ++surfaces_scored;
      for (int r = 0; r < vis.height; ++r)
        for (int c = 0; c < vis.width; ++c) {
          const int tvv = vis.at(c, r);
          if (tvv < 1 || tvv > 3) continue;
          Vector3d p = to + (c + 0.5) * tc * tu + (vis.height - r - 0.5) * tc * tv;
          const int i = static_cast<int>(std::floor((p - mo).dot(mu) / mc));
          const int j = static_cast<int>(std::floor((p - mo).dot(mv) / mc));
          int cls = 0;
          if (i >= 0 && j >= 0 && i < mwid && j < mhei) {
            const std::uint8_t* px = &lab[(static_cast<std::size_t>(mhei - 1 - j) * mwid + i) * 3];
            cls = static_cast<int>(label_of_colour(px[0], px[1], px[2]));
          }
          ++conf[tvv][cls];
        }
    }
    if (surfaces_scored > 0) {
      json per = json::object(), cm = json::array();
      const char* names[] = {"", "occupied", "occluded", "empty"};
      for (int t = 1; t <= 3; ++t) {
        std::size_t tot = 0;
        for (int m = 0; m < 6; ++m) tot += conf[t][m];
        // A model "opening" cell is an empty cell that opening detection explained; an
        // "unobserved" one (no origin known) is right where the truth has it hidden.
        const std::size_t ok = t == 3 ? conf[3][3] + conf[3][4] : t == 2 ? conf[2][2] + conf[2][5] : conf[t][t];
        per[names[t]] = tot ? double(ok) / tot : 1.0;
        cm.push_back({{"truth", names[t]}, {"model_none", conf[t][0]}, {"model_occupied", conf[t][1]}, {"model_occluded", conf[t][2]},
                      {"model_empty", conf[t][3]}, {"model_opening", conf[t][4]}, {"model_unobserved", conf[t][5]}});
      }
      rep["labels"] = {{"surfaces", surfaces_scored}, {"accuracy", per}, {"confusion", cm}};
    }
  }

  // Reconstructed points.
  if (!reconstructed_ply.empty()) {
    io::Scan s = io::read_scan(reconstructed_ply);
    const Attribute* src = s.cloud.find("source");
    if (!src) throw InputError(reconstructed_ply + ": no 'source' property (0 measured, 1 reconstructed)");
    double sq = 0;
    std::size_t n = 0, in_openings = 0;
    for (std::size_t i = 0; i < s.cloud.size(); ++i) {
      if (src->data[i] != 1) continue;
      Vec3d w = s.cloud.world(i);
      Vector3d p(w[0], w[1], w[2]);
      double best = 1e300;
      const Poly* near = nullptr;
      for (auto& t : T) {
        double dd = t.distance(p);
        if (dd < best) best = dd, near = &t;
      }
      sq += best * best, ++n;
      if (near && near->kind == "wall")
        for (auto& o : near->openings) {
          Rect r = rect_in(*near, o["corners"]);
          double u = (p - near->o).dot(near->ax), v = (p - near->o).dot(near->ay);
          if (u > r.u0 && u < r.u1 && v > r.v0 && v < r.v1) { ++in_openings; break; }
        }
    }
    rep["reconstructed"] = {{"points", n}, {"rms_m", n ? std::sqrt(sq / n) : 0.0}, {"in_openings", in_openings}};
  }

  rep["rooms"] = eval_rooms(truth, model, T, M, matches);
  const auto& w = rep["surfaces"]["wall"];
  const auto& o = rep["openings"];
  char line[400];
  std::snprintf(line, sizeof line, "walls %d/%d matched (%d spurious), max offset %.1f cm, max angle %.2f deg; ISPRS completeness %.3f correctness %.3f; openings P %.2f R %.2f; rooms %d/%d (model %d), min IoU %.3f",
                w["matched"].get<int>(), w["truth"].get<int>(), w["spurious"].get<int>(), rep["surfaces"]["max_offset_cm"].get<double>(),
                rep["surfaces"]["max_angle_deg"].get<double>(), rep["walls_isprs"]["completeness"].get<double>(),
                rep["walls_isprs"]["correctness"].get<double>(), o["precision"].get<double>(), o["recall"].get<double>(), rep["rooms"]["matched"].get<int>(), rep["rooms"]["truth"].get<int>(),
                rep["rooms"]["model"].get<int>(), rep["rooms"]["min_iou"].get<double>());
  rep["summary"] = line;
  return rep;
}

json model_from_truth(const json& truth) {
  json rooms = json::array();
  for (const auto& r : truth["rooms"]) {
    json surfaces = json::array();
    for (const auto& w : r["walls"]) {
      json ops = json::array();
      for (const auto& o : w["openings"])
        ops.push_back({{"id", o["id"]}, {"kind", o["kind"]}, {"confidence", 1.0}, {"corners", o["corners"]},
                       {"width", o["width"]}, {"height", o["height"]}, {"sill", o["sill"]}});
      surfaces.push_back({{"id", w["id"]}, {"kind", "wall"}, {"plane", w["plane"]}, {"corners", w["corners"]}, {"openings", ops}});
    }
    for (const char* kind : {"floor", "ceiling"}) {
      const double z = r[std::string(kind) + "_z"].get<double>();
      json c = json::array();
      for (auto& q : r["polygon"]) c.push_back({q[0], q[1], z});
      if (kind[0] == 'c') std::reverse(c.begin(), c.end());
      surfaces.push_back({{"id", r["id"].get<std::string>() + "." + (kind[0] == 'f' ? "F" : "C")}, {"kind", kind},
                          {"plane", {{"normal", {0.0, 0.0, kind[0] == 'f' ? 1.0 : -1.0}}, {"d", kind[0] == 'f' ? -z : z}}}, {"corners", c}});
    }
    rooms.push_back({{"id", r["id"]}, {"floor_z", r["floor_z"]}, {"ceiling_z", r["ceiling_z"]}, {"polygon", r["polygon"]}, {"surfaces", surfaces}});
  }
  return {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"origin_offset", {0.0, 0.0, 0.0}}, {"rooms", rooms}, {"warnings", json::array()}};
}

}  // namespace roomtrace
