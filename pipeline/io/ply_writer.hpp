#pragma once
#include <functional>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"

namespace roomtrace::io {

struct PlyWriteOptions {
  bool binary = true;       // binary_little_endian, else ascii
  bool double_xyz = false;  // also chosen automatically when |offset| > 1e4 m (float would lose mm)
};

// Writes world coordinates and every attribute (rgb as uchar red/green/blue, normal as
// nx/ny/nz, label/instance/scan_id/surface/source as int, the rest float). Atomic.
void write_ply(const std::string& path, const PointCloud& cloud, const PlyWriteOptions& opt = {});

// A column of write_ply_streamed: its PLY type. Values come in as float; the integer types
// take them rounded, and a value outside the type's range is an error (not wrapped).
struct PlyColumn {
  enum Type { u8, u16, i32, f32 };
  std::string name;
  Type type = f32;
};

// A binary PLY written point by point, for clouds too large to hold (the reconstructed
// cloud): `columns` after x y z. The vertex count, unknown until the end, is patched into a
// header slot kept by a padded comment. Atomic like write_ply.
class PlyPointSink {
 public:
  virtual ~PlyPointSink() = default;
  virtual void add(const Vec3d& world, const float* values) = 0;  // values: one per column
  // The same point as the record bytes add() would write (record_bytes() of them), made on any
  // thread; add_records(records, n) then takes n such records in order, as n add() calls.
  virtual std::size_t record_bytes() const = 0;
  virtual void encode(const Vec3d& world, const float* values, char* record) const = 0;
  virtual void add_records(const char* records, std::size_t n) = 0;
  // True when a record is the point as 3 floats, then the columns' bytes (each a function of
  // its value alone): a caller may then write a record's coordinates itself.
  virtual bool float_xyz() const = 0;
};
// Returns the number of points written.
std::size_t write_ply_streamed(const std::string& path, const Vec3d& offset, const std::vector<PlyColumn>& columns,
                               const std::function<void(PlyPointSink&)>& produce);

}  // namespace roomtrace::io
