#include <sys/stat.h>

#include <cstring>
#include <filesystem>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace fs = std::filesystem;

AttrSlot canonical_attribute(const std::string& column) {
  const std::string c = lower(column);
  AttrSlot s;
  if (c == "x") return s.axis = 0, s;
  if (c == "y") return s.axis = 1, s;
  if (c == "z") return s.axis = 2, s;
  auto comp = [&](const char* n, int k, int of) { s.name = n, s.component = k, s.components = of; return s; };
  if (c == "nx" || c == "normal_x") return comp("normal", 0, 3);
  if (c == "ny" || c == "normal_y") return comp("normal", 1, 3);
  if (c == "nz" || c == "normal_z") return comp("normal", 2, 3);
  if (c == "red" || c == "r" || c == "diffuse_red") return comp("rgb", 0, 3);
  if (c == "green" || c == "g" || c == "diffuse_green") return comp("rgb", 1, 3);
  if (c == "blue" || c == "b" || c == "diffuse_blue") return comp("rgb", 2, 3);
  if (c == "intensity" || c == "scalar_intensity" || c == "i" || c == "reflectance" || c == "scalar_reflectance")
    return comp("intensity", 0, 1);
  if (c == "label" || c == "class" || c == "classification" || c == "sem20" || c == "semantic" || c == "scalar_label")
    return comp("label", 0, 1);
  if (c == "instance" || c == "instance_id" || c == "scalar_instance") return comp("instance", 0, 1);
  if (c == "scan" || c == "scan_id" || c == "scan_index" || c == "point_source_id") return comp("scan_id", 0, 1);
  return comp(column.c_str(), 0, 1);
}

std::string detect_format(const std::string& path) {
  FilePtr f = open_input(path);
  char head[16] = {0};
  std::size_t n = std::fread(head, 1, sizeof head, f.get());
  std::string ext = lower(fs::path(path).extension().string());
  if (n >= 8 && std::memcmp(head, "ASTM-E57", 8) == 0) return "e57";
  if (n >= 4 && std::memcmp(head, "LASF", 4) == 0) return ext == ".laz" ? "laz" : "las";
  if (n >= 4 && std::memcmp(head, "ply", 3) == 0 && (head[3] == '\n' || head[3] == '\r')) return "ply";
  std::string_view h(head, n);
  if (h.find("# .PCD") == 0 || h.find("VERSION") == 0 || h.find("FIELDS") == 0) return "pcd";
  if (ext == ".ply") return "ply";
  if (ext == ".pcd") return "pcd";
  if (ext == ".las") return "las";
  if (ext == ".laz") return "laz";
  if (ext == ".e57") return "e57";
  if (ext == ".3d") return "uos";
  if (ext == ".pts") return "pts";
  if (ext == ".xyz" || ext == ".txt" || ext == ".csv" || ext == ".asc") return "xyz";
  if (n == 0) throw InputError(path + ": empty file");
  throw InputError(path + ": unknown scan format (extension '" + ext +
                   "'); known: ply, xyz/txt/pts, pcd, 3DTK .3d (uos), las, e57");
}

namespace {
std::string pose_beside(const std::string& path) {
  for (const char* ext : {".frames", ".pose"}) {
    fs::path p = fs::path(path).replace_extension(ext);
    if (fs::is_regular_file(p)) return p.string();
  }
  return "";
}
}  // namespace

std::vector<Scan> read_scans(const std::string& path, const ReadOptions& opt) {
  const std::string format = opt.format.empty() ? detect_format(path) : lower(opt.format);
  if (format != "e57") {
    std::vector<Scan> one;  // not {read_scan(...)}: an initializer list would copy the whole cloud
    one.push_back(read_scan(path, opt));
    return one;
  }
  FilePtr f = open_input(path);
  std::vector<Scan> all = read_e57(f.get(), path, opt), out;
  std::size_t points = 0;
  for (auto& s : all) {
    points += s.cloud.size() + s.cloud.streamed;
    const std::string what = path + ": scan " + std::to_string(s.e57_index) + (s.e57_name.empty() ? "" : " '" + s.e57_name + "'");
    if (s.dropped_invalid > 0) s.warnings.push_back(what + ": dropped " + std::to_string(s.dropped_invalid) + " invalid points (invalid state set)");
    if (s.cloud.dropped_nonfinite > 0)
      s.warnings.push_back(what + ": dropped " + std::to_string(s.cloud.dropped_nonfinite) + " points with NaN/Inf coordinates");
    if (s.cloud.empty() && s.cloud.streamed == 0) continue;  // an empty scan of a multi-scan file is no scan of the job
    out.push_back(std::move(s));
  }
  if (opt.header_only) return all;  // no points read yet
  if (points == 0)
    throw InputError(path + ": no valid points (" + std::to_string(all.size()) + (all.size() == 1 ? " scan" : " scans") + " in /data3D)");
  return out;
}

Scan read_scan(const std::string& path, const ReadOptions& opt) {
  Scan s;
  s.file = path;
  s.format = opt.format.empty() ? detect_format(path) : lower(opt.format);
  if (s.format == "e57") {
    std::vector<Scan> v = read_scans(path, opt);
    if (v.size() != 1)
      throw InputError(path + ": holds " + std::to_string(v.size()) + " scans with points; select one (manifest \"scan\")");
    return std::move(v[0]);
  }
  if (s.format == "laz") throw InputError(path + ": LAZ is not supported yet; decompress to LAS (laszip) or export to PLY");
  // Text formats have no header count: nothing to read up front.
  const bool text = s.format == "xyz" || s.format == "txt" || s.format == "pts" || s.format == "uos" || s.format == "xyz3dtk";
  if (opt.header_only && text) return s;
  FilePtr f = open_input(path);
  if (s.format == "ply") s.cloud = read_ply(f.get(), path, opt);
  else if (s.format == "xyz" || s.format == "txt") s.cloud = read_text(f.get(), path, opt, false);
  else if (s.format == "pts") s.cloud = read_text(f.get(), path, opt, true);
  else if (s.format == "pcd") s.cloud = read_pcd(f.get(), path, opt);
  else if (s.format == "las") s.cloud = read_las(f.get(), path, opt);
  else if (s.format == "uos" || s.format == "xyz3dtk") {
    std::string pose = opt.pose_file.empty() ? pose_beside(path) : opt.pose_file;
    if (pose.empty()) s.warnings.push_back(path + ": no .pose or .frames beside the 3DTK scan; identity pose used");
    s.cloud = read_3dtk(f.get(), path, opt, s.format == "xyz3dtk", pose);
  } else {
    throw InputError(path + ": unknown format '" + s.format + "'; known: ply, xyz, pts, pcd, uos, xyz3dtk, las, e57");
  }
  if (s.cloud.dropped_nonfinite > 0)
    s.warnings.push_back(path + ": dropped " + std::to_string(s.cloud.dropped_nonfinite) + " points with NaN/Inf coordinates");
  if (s.cloud.empty() && s.cloud.streamed == 0 && !opt.header_only) throw InputError(path + ": no valid points");
  return s;
}

}  // namespace roomtrace::io
