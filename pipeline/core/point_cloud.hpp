#pragma once
// The one point cloud type: float positions relative to a double origin offset, plus
// optional named attributes stored as float arrays (integers are exact up to 2^24).
#include <array>
#include <cstddef>
#include <deque>
#include <optional>
#include <string>
#include <vector>

namespace roomtrace {

using Vec3d = std::array<double, 3>;

struct Attribute {
  std::string name;      // canonical: intensity, rgb, normal, label, instance, scan_id; else as read
  int components = 1;    // rgb and normal have 3
  std::vector<float> data;  // size() == components * points
};

class PointCloud {
 public:
  // World position = offset + local float position. Set before adding points; if never set,
  // the first point added fixes it (rounded to whole metres).
  void set_offset(const Vec3d& o);
  bool has_offset() const { return offset_set_; }
  const Vec3d& offset() const { return offset_; }

  std::size_t size() const { return xyz_.size() / 3; }
  bool empty() const { return xyz_.empty(); }
  void reserve(std::size_t n);

  // Adds a point given in world coordinates; the caller appends its attribute values too.
  void add_world(double x, double y, double z) {
    if (!offset_set_) set_offset_from(x, y, z);
    xyz_.push_back(static_cast<float>(x - offset_[0]));
    xyz_.push_back(static_cast<float>(y - offset_[1]));
    xyz_.push_back(static_cast<float>(z - offset_[2]));
  }
  // Bulk path for readers: makes room for n more points and returns their local storage;
  // truncate() gives back what was not used. Attributes are not touched.
  float* grow(std::size_t n) {
    xyz_.resize(xyz_.size() + 3 * n);
    return xyz_.data() + xyz_.size() - 3 * n;
  }
  void truncate(std::size_t points) { xyz_.resize(3 * points); }
  void ensure_offset(double x, double y, double z) {
    if (!offset_set_) set_offset_from(x, y, z);
  }
  const float* local(std::size_t i) const { return &xyz_[3 * i]; }
  float* local_mut(std::size_t i) { return &xyz_[3 * i]; }
  Vec3d world(std::size_t i) const {
    return {offset_[0] + xyz_[3 * i], offset_[1] + xyz_[3 * i + 1], offset_[2] + xyz_[3 * i + 2]};
  }
  const std::vector<float>& xyz() const { return xyz_; }
  std::vector<float>& xyz_mut() { return xyz_; }

  Attribute* find(const std::string& name);
  const Attribute* find(const std::string& name) const;
  // Adds (or returns the existing) attribute; new ones are zero-filled to the current size.
  // References stay valid when more attributes are added (a deque).
  Attribute& attribute(const std::string& name, int components = 1);
  int index_of(const std::string& name) const;  // -1 when absent
  const std::deque<Attribute>& attributes() const { return attrs_; }
  std::deque<Attribute>& attributes_mut() { return attrs_; }

  // Keeps only the points whose indices are given (ascending), attributes included.
  PointCloud subset(const std::vector<std::size_t>& indices) const;
  // Appends another cloud, re-based to this cloud's offset; attributes missing on one side are zero.
  void append(const PointCloud& other);

  // Axis-aligned bounds in world coordinates; zeros for an empty cloud.
  std::pair<Vec3d, Vec3d> bounds() const;

  // A job's merged cloud holds its scans one after another: scan k is the points from
  // scan_starts[k] to scan_starts[k + 1] (or the end). It stands for a per-point scan_id
  // attribute (4 bytes a point); subset() turns it back into that attribute.
  std::vector<std::size_t> scan_starts;
  // The scan of point i: the scan_id attribute, else scan_starts, else 0.
  int scan_of(std::size_t i) const;

  std::optional<Vec3d> origin;       // scanner position (world), when known
  std::size_t dropped_nonfinite = 0; // NaN/Inf points skipped while reading
  std::size_t streamed = 0;          // points a reader handed to ReadOptions::on_points and did not keep

 private:
  void set_offset_from(double x, double y, double z);
  Vec3d offset_{0, 0, 0};
  bool offset_set_ = false;
  std::vector<float> xyz_;
  std::deque<Attribute> attrs_;
};

}  // namespace roomtrace
