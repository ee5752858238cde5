// 3DTK scans: "uos" (.3d: x y z [extra], left-handed, y up, cm) and "xyz" (right-handed,
// z up, cm), with the pose from .pose (translation cm; Euler angles deg) or .frames.
#include <Eigen/Geometry>
#include <cmath>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/parse_util.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace {

// 4x4 transform in 3DTK's own (left-handed, y-up, cm) frame.
Eigen::Matrix4d read_pose(const std::string& path) {
  FilePtr f = open_input(path);
  ByteReader r(f.get(), path);
  std::string_view line;
  std::vector<std::string_view> tok;
  const bool frames = path.size() >= 7 && path.compare(path.size() - 7, 7, ".frames") == 0;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (frames) {
    bool any = false;
    while (r.getline(line, 1u << 16)) {
      split_ws(line, tok);
      if (tok.empty()) continue;
      if (tok.size() < 16) r.fail(".frames line has " + std::to_string(tok.size()) + " numbers, expected 16 (+ state)");
      for (int i = 0; i < 16; ++i) {
        double v;
        if (!parse_double(tok[i], v) || !std::isfinite(v)) r.fail("not a number: " + shown(tok[i]));
        m(i % 4, i / 4) = v;  // column-major
      }
      any = true;
    }
    if (!any) throw InputError(path + ": empty .frames file");
    return m;
  }
  double v[6];
  for (int l = 0; l < 2; ++l) {
    if (!r.getline(line, 1u << 16)) throw InputError(path + ": .pose needs 2 lines (translation, Euler angles), has " + std::to_string(l));
    split_ws(line, tok);
    if (tok.size() != 3) r.fail(".pose line has " + std::to_string(tok.size()) + " numbers, expected 3");
    for (int i = 0; i < 3; ++i)
      if (!parse_double(tok[i], v[3 * l + i]) || !std::isfinite(v[3 * l + i])) r.fail("not a number: " + shown(tok[i]));
  }
  const double d2r = M_PI / 180.0;
  // 3DTK's EulerToMatrix4: R = Rx(θx) · Ry(θy) · Rz(θz).
  Eigen::Matrix3d R = (Eigen::AngleAxisd(v[3] * d2r, Eigen::Vector3d::UnitX()) *
                       Eigen::AngleAxisd(v[4] * d2r, Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(v[5] * d2r, Eigen::Vector3d::UnitZ())).toRotationMatrix();
  m.block<3, 3>(0, 0) = R;
  m.block<3, 1>(0, 3) = Eigen::Vector3d(v[0], v[1], v[2]);
  return m;
}

// 3DTK (left-handed, y up, cm) → roomtrace (right-handed, z up, m).
inline Eigen::Vector3d to_rh(const Eigen::Vector3d& p) { return Eigen::Vector3d(p.z(), -p.x(), p.y()) * 0.01; }

}  // namespace

PointCloud read_3dtk(std::FILE* f, const std::string& name, const ReadOptions& opt, bool rh_xyz,
                     const std::string& pose_path) {
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  if (!pose_path.empty()) pose = read_pose(pose_path);
  const Eigen::Matrix3d R = pose.block<3, 3>(0, 0);
  const Eigen::Vector3d t = pose.block<3, 1>(0, 3);

  ByteReader r(f, name);
  r.on_read = opt.on_bytes;
  PointCloud cloud;
  if (opt.offset) cloud.set_offset(*opt.offset);
  std::string_view line;
  std::vector<std::string_view> tok;
  bool any = false;
  while (r.getline(line, opt.max_line)) {
    split_ws(line, tok);
    if (tok.empty() || tok[0].front() == '#') continue;
    any = true;
    if (tok.size() < 3) r.fail("expected x y z, got " + std::to_string(tok.size()) + " values");
    double v[3];
    for (int i = 0; i < 3; ++i)
      if (!parse_double(tok[i], v[i])) r.fail("not a number: " + shown(tok[i]));
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) {
      ++cloud.dropped_nonfinite;
      continue;
    }
    Eigen::Vector3d p(v[0], v[1], v[2]);
    if (rh_xyz) p = Eigen::Vector3d(-p.y(), p.z(), p.x());  // RH z-up cm → 3DTK frame
    Eigen::Vector3d w = to_rh(R * p + t);
    cloud.add_world(w.x(), w.y(), w.z());
  }
  if (!any && cloud.dropped_nonfinite == 0) throw InputError(name + ": empty file");
  Eigen::Vector3d o = to_rh(t);
  cloud.origin = Vec3d{o.x(), o.y(), o.z()};
  return cloud;
}

}  // namespace roomtrace::io
