// IFC4 (ISO 10303-21 text) written directly: no IFC library is packaged for Debian 12.
#include <openssl/evp.h>

#include <cmath>
#include <ctime>
#include <map>
#include <sstream>
#include <stdexcept>

#include "export/exporters.hpp"
#include "pipeline/core/atomic_file.hpp"

namespace roomtrace::exporter {
using nlohmann::json;

std::string ifc_guid(const std::string& seed) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(seed.data(), seed.size(), md, &n, EVP_sha256(), nullptr);
  md[6] = static_cast<unsigned char>((md[6] & 0x0f) | 0x50);  // a name-based (v5-style) UUID
  md[8] = static_cast<unsigned char>((md[8] & 0x3f) | 0x80);
  static const char* chars = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_$";
  // 128 bits -> 22 characters: the first carries 2 bits, the other 21 carry 6 each.
  std::string out;
  unsigned bits = 0, nbits = 0, idx = 0;
  auto next_bit = [&]() {
    if (nbits == 0) bits = md[idx++], nbits = 8;
    --nbits;
    return (bits >> nbits) & 1u;
  };
  unsigned first = (next_bit() << 1) | next_bit();
  out += chars[first];
  for (int c = 0; c < 21; ++c) {
    unsigned v = 0;
    for (int b = 0; b < 6; ++b) v = (v << 1) | next_bit();
    out += chars[v];
  }
  return out;
}

namespace {

std::string str(const std::string& s) {  // an IFC string literal (ASCII; quotes doubled)
  std::string o = "'";
  for (char c : s) {
    if (c == '\'') o += "''";
    else if (c == '\\') o += "\\\\";
    else if (static_cast<unsigned char>(c) >= 32 && static_cast<unsigned char>(c) < 127) o += c;
  }
  return o + "'";
}
std::string num(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.6f", v);
  std::string s(b);
  while (s.size() > 1 && s.back() == '0' && s[s.size() - 2] != '.') s.pop_back();
  return s;
}

class Writer {
 public:
  int add(const std::string& entity) {
    lines_ << "#" << ++n_ << "=" << entity << ";\n";
    return n_;
  }
  std::string ref(int k) const { return "#" + std::to_string(k); }
  std::string refs(const std::vector<int>& ks) const {
    std::string o = "(";
    for (std::size_t i = 0; i < ks.size(); ++i) o += (i ? "," : "") + ref(ks[i]);
    return o + ")";
  }
  int point(double x, double y, double z) { return add("IFCCARTESIANPOINT((" + num(x) + "," + num(y) + "," + num(z) + "))"); }
  int point2(double x, double y) { return add("IFCCARTESIANPOINT((" + num(x) + "," + num(y) + "))"); }
  int dir(double x, double y, double z) { return add("IFCDIRECTION((" + num(x) + "," + num(y) + "," + num(z) + "))"); }
  int placement3(double x, double y, double z, double ax, double ay, double az, double rx, double ry, double rz) {
    return add("IFCAXIS2PLACEMENT3D(" + ref(point(x, y, z)) + "," + ref(dir(ax, ay, az)) + "," + ref(dir(rx, ry, rz)) + ")");
  }
  std::string text() const { return lines_.str(); }

 private:
  std::ostringstream lines_;
  int n_ = 0;
};

}  // namespace

void write_ifc(const json& model, const std::string& path, const std::string& job_id, const IfcOptions& opt) {
  if (!(opt.wall_thickness > 0) || !(opt.slab_thickness > 0)) throw std::invalid_argument("ifc: wall and slab thickness must be positive");
  Writer w;
  auto gid = [&](const std::string& what) { return str(ifc_guid(job_id + "/" + what)); };
  const int context_origin = w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0);
  const int ctx = w.add("IFCGEOMETRICREPRESENTATIONCONTEXT($,'Model',3,1.E-05," + w.ref(context_origin) + ",$)");
  const int body = w.add("IFCGEOMETRICREPRESENTATIONSUBCONTEXT('Body','Model',*,*,*,*," + w.ref(ctx) + ",$,.MODEL_VIEW.,$)");
  const int u_len = w.add("IFCSIUNIT(*,.LENGTHUNIT.,$,.METRE.)"), u_area = w.add("IFCSIUNIT(*,.AREAUNIT.,$,.SQUARE_METRE.)");
  const int u_vol = w.add("IFCSIUNIT(*,.VOLUMEUNIT.,$,.CUBIC_METRE.)"), u_ang = w.add("IFCSIUNIT(*,.PLANEANGLEUNIT.,$,.RADIAN.)");
  const int units = w.add("IFCUNITASSIGNMENT(" + w.refs({u_len, u_area, u_vol, u_ang}) + ")");
  const int project = w.add("IFCPROJECT(" + gid("project") + ",$," + str("roomtrace " + job_id) + ",$,$,$,$,(" + w.ref(ctx) + ")," + w.ref(units) + ")");
  const int site_pl = w.add("IFCLOCALPLACEMENT($," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + ")");
  const int site = w.add("IFCSITE(" + gid("site") + ",$,'Site',$,$," + w.ref(site_pl) + ",$,$,.ELEMENT.,$,$,$,$,$)");
  const int bld_pl = w.add("IFCLOCALPLACEMENT(" + w.ref(site_pl) + "," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + ")");
  const int building = w.add("IFCBUILDING(" + gid("building") + ",$,'Building',$,$," + w.ref(bld_pl) + ",$,$,.ELEMENT.,$,$,$)");
  const double floor0 = model["rooms"].empty() ? 0.0 : model["rooms"][0].value("floor_z", 0.0);
  const int st_pl = w.add("IFCLOCALPLACEMENT(" + w.ref(bld_pl) + "," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + ")");
  const int storey = w.add("IFCBUILDINGSTOREY(" + gid("storey") + ",$,'Storey 0',$,$," + w.ref(st_pl) + ",$,$,.ELEMENT.," + num(floor0) + ")");
  w.add("IFCRELAGGREGATES(" + gid("agg/project") + ",$,$,$," + w.ref(project) + ",(" + w.ref(site) + "))");
  w.add("IFCRELAGGREGATES(" + gid("agg/site") + ",$,$,$," + w.ref(site) + ",(" + w.ref(building) + "))");
  w.add("IFCRELAGGREGATES(" + gid("agg/building") + ",$,$,$," + w.ref(building) + ",(" + w.ref(storey) + "))");

  // An extruded rectangle or polygon as a product's body.
  auto shape = [&](int solid) {
    const int rep = w.add("IFCSHAPEREPRESENTATION(" + w.ref(body) + ",'Body','SweptSolid',(" + w.ref(solid) + "))");
    return w.add("IFCPRODUCTDEFINITIONSHAPE($,$,(" + w.ref(rep) + "))");
  };
  auto rect_solid = [&](double cx, double cy, double xdim, double ydim, double depth) {
    const int p2 = w.add("IFCAXIS2PLACEMENT2D(" + w.ref(w.point2(cx, cy)) + "," + w.ref(w.add("IFCDIRECTION((1.,0.))")) + ")");
    const int prof = w.add("IFCRECTANGLEPROFILEDEF(.AREA.,$," + w.ref(p2) + "," + num(xdim) + "," + num(ydim) + ")");
    return w.add("IFCEXTRUDEDAREASOLID(" + w.ref(prof) + "," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + "," + w.ref(w.dir(0, 0, 1)) + "," +
                 num(depth) + ")");
  };
  auto poly_solid = [&](const json& polygon, double dz, double depth) {
    std::vector<int> pts;
    for (const auto& p : polygon) pts.push_back(w.point2(p[0], p[1]));
    if (!pts.empty()) pts.push_back(pts.front());  // closed
    const int line = w.add("IFCPOLYLINE(" + w.refs(pts) + ")");
    const int prof = w.add("IFCARBITRARYCLOSEDPROFILEDEF(.AREA.,$," + w.ref(line) + ")");
    return w.add("IFCEXTRUDEDAREASOLID(" + w.ref(prof) + "," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + "," + w.ref(w.dir(0, 0, dz)) + "," +
                 num(depth) + ")");
  };
  // Wall elements: model.json's `walls` (a wall between rooms carries every room's face on
  // it and is written once); a wall face no element names is a wall of its own.
  std::map<std::string, const json*> face_of;
  for (const auto& room : model["rooms"])
    for (const auto& s : room["surfaces"])
      if (s["kind"] == "wall") face_of[s["id"]] = &s;
  struct Element {
    std::string id;
    std::vector<std::string> faces;  // the first gives the axis
    double thickness;
  };
  std::vector<Element> elements;
  std::map<std::string, std::size_t> element_of;
  for (const auto& e : model.value("walls", json::array())) {
    std::vector<std::string> faces;
    for (const auto& f : e["faces"])
      if (face_of.count(f) && !element_of.count(f)) faces.push_back(f);
    if (faces.empty()) continue;
    for (auto& f : faces) element_of[f] = elements.size();
    const double t = e.contains("thickness") && e["thickness"].is_number() && e["thickness"].get<double>() > 0 ? e["thickness"].get<double>() : opt.wall_thickness;
    elements.push_back({e.value("id", "WE" + std::to_string(elements.size() + 1)), faces, t});
  }
  for (auto& [sid, s] : face_of)
    if (!element_of.count(sid)) element_of[sid] = elements.size(), elements.push_back({sid, {sid}, opt.wall_thickness});
  std::vector<int> in_storey, wall_entity(elements.size());
  for (std::size_t e = 0; e < elements.size(); ++e) {
    const auto& [eid, faces, t] = elements[e];
    const json& c = (*face_of[faces[0]])["corners"];
    const double x0 = c[0][0], y0 = c[0][1];
    const double ax = c[3][0].get<double>() - x0, ay = c[3][1].get<double>() - y0, L0 = std::hypot(ax, ay);
    const double dx = ax / L0, dy = ay / L0;
    // Local x along the first face, y = z × x into its room: the body lies at y in [-t, 0].
    double u0 = 0, u1 = L0, zb = 1e300, zt = -1e300;
    for (const auto& f : faces)
      for (const auto& p : (*face_of[f])["corners"]) {
        const double u = (p[0].get<double>() - x0) * dx + (p[1].get<double>() - y0) * dy;
        u0 = std::min(u0, u), u1 = std::max(u1, u), zb = std::min(zb, p[2].get<double>()), zt = std::max(zt, p[2].get<double>());
      }
    std::string tag;
    for (const auto& f : faces) tag += (tag.empty() ? "" : " ") + f;
    const int pl = w.add("IFCLOCALPLACEMENT(" + w.ref(st_pl) + "," + w.ref(w.placement3(x0 + u0 * dx, y0 + u0 * dy, zb - floor0, 0, 0, 1, dx, dy, 0)) + ")");
    const int wall = w.add("IFCWALL(" + gid("wall/" + tag) + ",$," + str(eid) + "," + str("faces " + tag) + ",$," + w.ref(pl) + "," +
                           w.ref(shape(rect_solid((u1 - u0) / 2, -t / 2, u1 - u0, t, zt - zb))) + "," + str(tag) + ",.STANDARD.)");
    wall_entity[e] = wall;
    in_storey.push_back(wall);
    // Openings of every face; a door between two rooms is on both faces and is one opening.
    std::vector<std::array<double, 3>> holes;  // u0, u1, is door
    for (const auto& f : faces)
      for (const auto& o : face_of[f]->value("openings", json::array())) {
        const std::string oid = o["id"];
        double ou0 = 1e300, ou1 = -1e300, oz0 = 1e300;
        for (const auto& p : o["corners"]) {
          const double u = (p[0].get<double>() - x0) * dx + (p[1].get<double>() - y0) * dy - u0;
          ou0 = std::min(ou0, u), ou1 = std::max(ou1, u), oz0 = std::min(oz0, p[2].get<double>() - zb);
        }
        const bool is_door = o["kind"] == "door";
        bool seen = false;
        for (auto& h : holes)
          seen = seen || ((h[2] > 0.5) == is_door && std::min(h[1], ou1) - std::max(h[0], ou0) > 0.5 * std::min(h[1] - h[0], ou1 - ou0));
        if (seen) continue;
        holes.push_back({ou0, ou1, is_door ? 1.0 : 0.0});
        const double ow = o["width"], oh = o["height"];
        const int opl = w.add("IFCLOCALPLACEMENT(" + w.ref(pl) + "," + w.ref(w.placement3(ou0, 0, oz0, 0, 0, 1, 1, 0, 0)) + ")");
        const int opening = w.add("IFCOPENINGELEMENT(" + gid("opening/" + oid) + ",$," + str("Opening " + oid) + ",$,$," + w.ref(opl) + "," +
                                  w.ref(shape(rect_solid(ow / 2, -t / 2, ow, t + 0.1, oh))) + ",$,.OPENING.)");
        w.add("IFCRELVOIDSELEMENT(" + gid("voids/" + oid) + ",$,$,$," + w.ref(wall) + "," + w.ref(opening) + ")");
        const int fpl = w.add("IFCLOCALPLACEMENT(" + w.ref(opl) + "," + w.ref(w.placement3(0, 0, 0, 0, 0, 1, 1, 0, 0)) + ")");
        const int panel = shape(rect_solid(ow / 2, -t / 2, ow, 0.05, oh));
        int filler;
        if (is_door)
          filler = w.add("IFCDOOR(" + gid(oid) + ",$," + str(oid) + ",$,$," + w.ref(fpl) + "," + w.ref(panel) + "," + str(oid) + "," + num(oh) + "," +
                         num(ow) + ",.DOOR.,.NOTDEFINED.,$)");
        else
          filler = w.add("IFCWINDOW(" + gid(oid) + ",$," + str(oid) + ",$,$," + w.ref(fpl) + "," + w.ref(panel) + "," + str(oid) + "," + num(oh) +
                         "," + num(ow) + ",.WINDOW.,.NOTDEFINED.,$)");
        w.add("IFCRELFILLSELEMENT(" + gid("fills/" + oid) + ",$,$,$," + w.ref(opening) + "," + w.ref(filler) + ")");
        in_storey.push_back(filler);
      }
  }
  for (const auto& room : model["rooms"]) {
    const std::string rid = room["id"];
    const double fz = room.value("floor_z", 0.0);
    const double cz = room["ceiling_z"].is_number() ? room["ceiling_z"].get<double>() : fz + 2.5;
    double area = 0;
    const auto& poly = room["polygon"];
    for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
      area += poly[j][0].get<double>() * poly[i][1].get<double>() - poly[i][0].get<double>() * poly[j][1].get<double>();
    area = std::fabs(area) / 2;
    const int sp_pl = w.add("IFCLOCALPLACEMENT(" + w.ref(st_pl) + "," + w.ref(w.placement3(0, 0, fz - floor0, 0, 0, 1, 1, 0, 0)) + ")");
    const int space = w.add("IFCSPACE(" + gid(rid) + ",$," + str(rid) + ",$,$," + w.ref(sp_pl) + "," + w.ref(shape(poly_solid(poly, 1, cz - fz))) +
                            ",$,.ELEMENT.,.INTERNAL.,$)");
    w.add("IFCRELAGGREGATES(" + gid("agg/storey/" + rid) + ",$,$,$," + w.ref(storey) + ",(" + w.ref(space) + "))");
    const int pa = w.add("IFCPROPERTYSINGLEVALUE('IsExternal',$,IFCBOOLEAN(.F.),$)");
    const int pr = w.add("IFCPROPERTYSINGLEVALUE('Reference',$,IFCIDENTIFIER(" + str(rid) + "),$)");
    const int pset = w.add("IFCPROPERTYSET(" + gid("pset/" + rid) + ",$,'Pset_SpaceCommon',$," + w.refs({pr, pa}) + ")");
    w.add("IFCRELDEFINESBYPROPERTIES(" + gid("defpset/" + rid) + ",$,$,$,(" + w.ref(space) + ")," + w.ref(pset) + ")");
    const int q1 = w.add("IFCQUANTITYAREA('NetFloorArea',$,$," + num(area) + ",$)");
    const int q2 = w.add("IFCQUANTITYLENGTH('Height',$,$," + num(cz - fz) + ",$)");
    const int qto = w.add("IFCELEMENTQUANTITY(" + gid("qto/" + rid) + ",$,'Qto_SpaceBaseQuantities',$,$," + w.refs({q1, q2}) + ")");
    w.add("IFCRELDEFINESBYPROPERTIES(" + gid("defqto/" + rid) + ",$,$,$,(" + w.ref(space) + ")," + w.ref(qto) + ")");
    for (const auto& s : room["surfaces"]) {
      const std::string sid = s["id"], kind = s["kind"];
      int element = 0;
      if (kind == "wall") {
        element = wall_entity[element_of[sid]];  // the room's face of a wall: its boundary, not a new wall
      } else if (kind == "floor") {
        const int pl = w.add("IFCLOCALPLACEMENT(" + w.ref(st_pl) + "," + w.ref(w.placement3(0, 0, fz - floor0, 0, 0, 1, 1, 0, 0)) + ")");
        element = w.add("IFCSLAB(" + gid(sid) + ",$," + str(sid) + ",$,$," + w.ref(pl) + "," + w.ref(shape(poly_solid(poly, -1, opt.slab_thickness))) +
                        "," + str(sid) + ",.FLOOR.)");
        in_storey.push_back(element);
      } else {
        const int pl = w.add("IFCLOCALPLACEMENT(" + w.ref(st_pl) + "," + w.ref(w.placement3(0, 0, cz - floor0, 0, 0, 1, 1, 0, 0)) + ")");
        element = w.add("IFCCOVERING(" + gid(sid) + ",$," + str(sid) + ",$,$," + w.ref(pl) + "," + w.ref(shape(poly_solid(poly, 1, 0.02))) + "," +
                        str(sid) + ",.CEILING.)");
        in_storey.push_back(element);
      }
      w.add("IFCRELSPACEBOUNDARY(" + gid("boundary/" + sid) + ",$," + str(sid) + ",$," + w.ref(space) + "," + w.ref(element) + ",$,.PHYSICAL.,.INTERNAL.)");
    }
  }
  if (!in_storey.empty())
    w.add("IFCRELCONTAINEDINSPATIALSTRUCTURE(" + gid("contained/storey") + ",$,$,$," + w.refs(in_storey) + "," + w.ref(storey) + ")");

  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%S", &tm);
  std::ostringstream f;
  f << "ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('ViewDefinition [ReferenceView_V1.2]'),'2;1');\n"
    << "FILE_NAME(" << str("model.ifc") << "," << str(stamp) << ",('roomtrace'),('roomtrace'),'roomtrace','roomtrace 0.1','');\n"
    << "FILE_SCHEMA(('IFC4'));\nENDSEC;\nDATA;\n"
    << w.text() << "ENDSEC;\nEND-ISO-10303-21;\n";
  write_text_atomic(path, f.str());
}

}  // namespace roomtrace::exporter
