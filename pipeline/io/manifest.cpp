#include "pipeline/io/manifest.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "pipeline/core/error.hpp"
#include "pipeline/core/json_schema.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"

namespace roomtrace::io {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Resolves `rel` inside `dir`, refusing absolute paths, ".." and symlinks that leave it.
std::string inside(const fs::path& dir, const std::string& rel, const std::string& where, const std::string& mpath) {
  fs::path p(rel);
  auto refuse = [&](const std::string& why) {
    throw InputError(mpath + ": " + where + ": '" + rel + "' " + why);
  };
  if (p.is_absolute()) refuse("is an absolute path; give it relative to the manifest's folder");
  for (const auto& part : p)
    if (part == "..") refuse("leaves the manifest's folder");
  std::error_code ec;
  fs::path base = fs::weakly_canonical(dir, ec);
  fs::path full = fs::weakly_canonical(dir / p, ec);
  auto b = base.string(), f = full.string();
  if (f.compare(0, b.size(), b) != 0 || (f.size() > b.size() && f[b.size()] != '/'))
    refuse("leaves the manifest's folder (through a link)");
  return (dir / p).string();
}

Vec3d vec3(const json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

}  // namespace

Manifest load_manifest(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open manifest");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for numbers like 1e999
    throw InputError(path + ": invalid JSON: " + std::string(e.what()).substr(std::string(e.what()).find(' ') + 1));
  }
  if (std::string err = validate_json(builtin_schema("manifest"), j); !err.empty()) throw InputError(path + ": " + err);

  Manifest m;
  m.path = path;
  const std::string units = j.value("units", "m");
  m.unit_scale = units == "cm" ? 0.01 : units == "mm" ? 0.001 : 1.0;
  const fs::path dir = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  for (std::size_t i = 0; i < j["scans"].size(); ++i) {
    const json& s = j["scans"][i];
    const std::string at = "scans[" + std::to_string(i) + "]";
    ScanEntry e;
    e.file = inside(dir, s["file"], at + ".file", path);
    e.format = s.value("format", "");
    e.columns = s.value("columns", "");
    e.frame = s.value("frame", "world");
    if (s.contains("scan")) e.scan = s["scan"].is_string() ? s["scan"].get<std::string>() : std::to_string(s["scan"].get<long long>());
    if (s.contains("origin")) e.origin = vec3(s["origin"]);
    if (s.contains("pose_file")) e.pose_file = inside(dir, s["pose_file"], at + ".pose_file", path);
    if (s.contains("pose")) {
      e.position = vec3(s["pose"]["position"]);
      if (s["pose"].contains("rotation_quat_wxyz")) {
        const auto& q = s["pose"]["rotation_quat_wxyz"];
        double n = 0;
        for (int k = 0; k < 4; ++k) n += q[k].get<double>() * q[k].get<double>();
        if (!(n > 1e-12)) throw InputError(path + ": " + at + ".pose.rotation_quat_wxyz: zero quaternion");
        for (int k = 0; k < 4; ++k) e.quat_wxyz[k] = q[k].get<double>() / std::sqrt(n);
      }
    }
    if (e.frame == "scanner" && !e.position)
      throw InputError(path + ": " + at + ".pose: required when frame is \"scanner\"");
    if (e.frame == "world" && e.position && !e.origin) e.origin = e.position;
    if (!fs::is_regular_file(e.file)) throw InputError(path + ": " + at + ".file: '" + std::string(s["file"]) + "' not found");
    m.scans.push_back(std::move(e));
  }
  return m;
}

std::vector<Scan> read_inputs(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base) {
  std::vector<Scan> out;
  for_each_input(files, manifest, base, [&](Scan&& s) { out.push_back(std::move(s)); });
  return out;
}

namespace {
std::vector<ScanEntry> entries_of(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base) {
  std::vector<ScanEntry> entries;
  if (manifest) entries = manifest->scans;
  for (const auto& f : files) {
    ScanEntry e;
    e.file = f;
    e.format = base.format;
    e.columns = base.columns;
    entries.push_back(e);
  }
  return entries;
}

std::uint64_t size_of(const std::string& path) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(path, ec);
  return ec ? 0 : static_cast<std::uint64_t>(n);
}

// A text scan's points: its size over the mean line length of its first 64 KiB.
std::uint64_t estimate_text_points(const std::string& path) {
  FilePtr f = open_input(path);
  std::vector<char> head(64u << 10);
  const std::size_t n = std::fread(head.data(), 1, head.size(), f.get());
  const auto lines = std::count(head.begin(), head.begin() + static_cast<std::ptrdiff_t>(n), '\n');
  if (lines == 0) return n > 0 ? 1 : 0;
  return static_cast<std::uint64_t>(static_cast<double>(size_of(path)) * static_cast<double>(lines) / static_cast<double>(n));
}
}  // namespace

std::vector<InputCount> count_inputs(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base) {
  std::vector<InputCount> out;
  for (const auto& e : entries_of(files, manifest, base)) {
    ReadOptions o = base;
    o.format = e.format.empty() ? detect_format(e.file) : e.format;
    o.columns = e.columns;
    o.scan = e.scan;
    o.pose_file = e.pose_file;
    o.header_only = true;
    bool counted = false;
    o.on_header = [&](std::uint64_t n) { out.push_back({e.file, n, size_of(e.file), true}), counted = true; };
    read_scans(e.file, o);
    if (!counted) out.push_back({e.file, estimate_text_points(e.file), size_of(e.file), false});
  }
  return out;
}

void for_each_input(const std::vector<std::string>& files, const Manifest* manifest, const ReadOptions& base,
                    const std::function<void(Scan&&)>& each, const std::function<void(double)>& progress) {
  const std::vector<ScanEntry> entries = entries_of(files, manifest, base);
  std::uint64_t total = 0, done = 0;
  for (const auto& e : entries) total += size_of(e.file);
  const double scale = manifest ? manifest->unit_scale : 1.0;
  std::optional<Vec3d> offset = base.offset;
  for (const auto& entry : entries) {
    ReadOptions o = base;
    const std::uint64_t size = size_of(entry.file);
    if (progress && total > 0)
      o.on_bytes = [&, size](std::uint64_t b) { progress(static_cast<double>(done + std::min(b, size)) / static_cast<double>(total)); };
    o.format = entry.format;
    o.columns = entry.columns;
    o.pose_file = entry.pose_file;
    o.scan = entry.scan;
    ScanEntry e = entry;
    const bool e57 = (e.format.empty() ? detect_format(e.file) : e.format) == "e57";
    if (!e.scan.empty() && !e57) throw InputError(e.file + ": \"scan\" selects a scan of an E57 file; this is not one");
    if (e57 && e.position) {  // the manifest's pose replaces the file's: read the scan in its own frame
      e.frame = "scanner";
      o.e57_apply_pose = false;
    }
    // Scanner-frame points are read on their own offset, then moved into the shared one.
    const bool may_transform = scale != 1.0 || e.frame == "scanner";
    o.offset = may_transform ? std::nullopt : offset;
    const bool scanner = e.frame == "scanner";
    const std::string fmt = o.format.empty() ? detect_format(e.file) : lower(o.format);
    o.format = fmt;  // detected once: read_scans need not read the file's head again
    const double sc = fmt == "uos" || fmt == "xyz3dtk" ? 1.0 : scale;  // the 3DTK reader makes them metres
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    if (scanner) {
      R = Eigen::Quaterniond(e.quat_wxyz[0], e.quat_wxyz[1], e.quat_wxyz[2], e.quat_wxyz[3]).toRotationMatrix();
      t = Eigen::Vector3d(e.position->data()) * scale;
    }
    auto move = [&](const Vec3d& w) { Eigen::Vector3d p = R * (Eigen::Vector3d(w[0], w[1], w[2]) * sc) + t; return Vec3d{p.x(), p.y(), p.z()}; };
    // Streamed: each window moved into the shared frame and offset as the whole scan is below.
    PointCloud moved;
    if (base.on_points) {
      o.on_points = [&](const float* xyz, std::size_t n, const Vec3d& at) {
        if (sc == 1.0 && !scanner && (!offset || at == *offset)) return base.on_points(xyz, n, at);
        if (offset && !moved.has_offset()) moved.set_offset(*offset);
        for (std::size_t i = 0; i < n; ++i) {
          const Vec3d w = move(Vec3d{at[0] + xyz[3 * i], at[1] + xyz[3 * i + 1], at[2] + xyz[3 * i + 2]});
          moved.add_world(w[0], w[1], w[2]);
        }
        base.on_points(moved.xyz().data(), n, moved.offset());
        moved.truncate(0);
      };
    }
    if (base.on_open) base.on_open(e.file);
    std::vector<Scan> read = read_scans(e.file, o);
    if (read.size() > 1 && (e.position || e.origin))
      throw InputError(e.file + ": holds " + std::to_string(read.size()) +
                       " scans; a manifest pose or origin needs one of them selected (\"scan\": index or guid)");
    for (Scan& s : read) {
      if (base.on_points) {
        hand_on_points(s.cloud, o);  // a reader that does not stream: its points now
        if (moved.has_offset()) s.cloud.set_offset(moved.offset());
        if (s.cloud.origin && (sc != 1.0 || scanner)) s.cloud.origin = move(*s.cloud.origin);
        else if (!s.cloud.origin && scanner) s.cloud.origin = Vec3d{t.x(), t.y(), t.z()};
      } else if (sc != 1.0 || scanner || (offset && s.cloud.offset() != *offset)) {
        PointCloud c;
        if (offset) c.set_offset(*offset);
        c.reserve(s.cloud.size());
        for (std::size_t i = 0; i < s.cloud.size(); ++i) {
          Vec3d w = move(s.cloud.world(i));
          c.add_world(w[0], w[1], w[2]);
        }
        c.attributes_mut() = std::move(s.cloud.attributes_mut());
        c.dropped_nonfinite = s.cloud.dropped_nonfinite;
        if (s.cloud.origin) c.origin = move(*s.cloud.origin);
        else if (scanner) c.origin = Vec3d{t.x(), t.y(), t.z()};
        s.cloud = std::move(c);
      }
      if (e.origin) s.cloud.origin = Vec3d{(*e.origin)[0] * scale, (*e.origin)[1] * scale, (*e.origin)[2] * scale};
      if (!offset) offset = s.cloud.offset();
      each(std::move(s));
    }
    done += size;
  }
}

}  // namespace roomtrace::io
