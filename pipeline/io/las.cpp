// LAS 1.2-1.4 uncompressed, point formats 0-10; scale and offset applied. LAZ is refused.
#include <cmath>
#include <cstring>

#include "pipeline/core/error.hpp"
#include "pipeline/io/byte_reader.hpp"
#include "pipeline/io/readers.hpp"

namespace roomtrace::io {
namespace {
template <class V>
V get(const char* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}
}  // namespace

PointCloud read_las(std::FILE* f, const std::string& name, const ReadOptions& opt) {
  ByteReader r(f, name);
  r.on_read = opt.on_bytes;
  if (r.fill(227) == 0) throw InputError(name + ": empty file");
  if (r.available() < 4 || std::memcmp(r.data(), "LASF", 4) != 0) r.fail_at_byte("not a LAS file (no 'LASF' signature)");
  if (r.available() < 227) r.fail_at_byte("truncated LAS header (" + std::to_string(r.available()) + " of 227 bytes)");
  const char* h = r.data();
  const int major = static_cast<std::uint8_t>(h[24]), minor = static_cast<std::uint8_t>(h[25]);
  if (major != 1 || minor < 0 || minor > 4)
    r.fail_at_byte("unsupported LAS version " + std::to_string(major) + "." + std::to_string(minor) + " (1.0-1.4 are read)");
  const std::uint16_t header_size = get<std::uint16_t>(h + 94);
  const std::uint32_t data_offset = get<std::uint32_t>(h + 96);
  const std::uint8_t raw_format = static_cast<std::uint8_t>(h[104]);
  const std::uint16_t rec_len = get<std::uint16_t>(h + 105);
  std::uint64_t count = get<std::uint32_t>(h + 107);
  const double scale[3] = {get<double>(h + 131), get<double>(h + 139), get<double>(h + 147)};
  const double offs[3] = {get<double>(h + 155), get<double>(h + 163), get<double>(h + 171)};
  if (raw_format & 0xC0)
    throw InputError(name + ": LAZ (compressed LAS) is not supported yet; decompress it to LAS (laszip) or export to PLY");
  const int fmt = raw_format;
  static const int min_len[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
  if (fmt > 10) r.fail_at_byte("unknown LAS point data format " + std::to_string(fmt));
  if (rec_len < min_len[fmt])
    r.fail_at_byte("point record length " + std::to_string(rec_len) + " too short for format " + std::to_string(fmt));
  if (major == 1 && minor >= 4 && header_size >= 255) {
    if (r.fill(255) < 255) r.fail_at_byte("truncated LAS 1.4 header");
    std::uint64_t c64 = get<std::uint64_t>(r.data() + 247);
    if (count == 0 || c64 > count) count = c64;
  }
  for (double s : scale)
    if (!(s > 0) || !std::isfinite(s)) r.fail_at_byte("LAS header: scale factor must be positive");
  if (data_offset < header_size) r.fail_at_byte("LAS header: point data offset " + std::to_string(data_offset) + " inside the header");
  // Skip the header and VLRs up to the point data.
  while (r.offset() < data_offset) {
    std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(data_offset - r.offset(), 1u << 20));
    std::size_t got = std::min(r.fill(want), want);
    if (got == 0) r.fail_at_byte("truncated: file ends before the point data offset " + std::to_string(data_offset));
    r.consume(got);
  }

  PointCloud cloud;
  if (opt.offset) cloud.set_offset(*opt.offset);
  const bool ext = fmt >= 6;
  int rgb_at = -1;
  if (fmt == 2) rgb_at = 20;
  else if (fmt == 3 || fmt == 5) rgb_at = 28;
  else if (fmt == 7 || fmt == 8 || fmt == 10) rgb_at = 30;
  Attribute* intensity = &cloud.attribute("intensity");
  Attribute* label = &cloud.attribute("label");      // LAS classification
  Attribute* scan_id = &cloud.attribute("scan_id");  // point source id
  Attribute* rgb = rgb_at >= 0 ? &cloud.attribute("rgb", 3) : nullptr;
  if (auto left = r.bytes_left(); left && count > *left / rec_len)
    r.fail_at_byte("truncated: header promises " + std::to_string(count) + " points (" + std::to_string(count * rec_len) +
                   " bytes) but only " + std::to_string(*left) + " bytes follow the header");
  if (opt.on_header) opt.on_header(count);
  if (opt.header_only) return cloud;
  if (!opt.on_points) cloud.reserve(r.reserve_hint(count, rec_len));

  const std::size_t batch = std::max<std::size_t>(1, (1u << 20) / rec_len);
  std::uint64_t k = 0;
  while (k < count) {
    std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(batch, count - k));
    std::size_t have = std::min(r.fill(want * rec_len) / rec_len, want);
    if (have == 0)
      r.fail_at_byte("truncated: header promises " + std::to_string(count) + " points, file has " + std::to_string(k));
    for (std::size_t j = 0; j < have; ++j) {
      const char* p = r.data() + j * rec_len;
      double x = get<std::int32_t>(p) * scale[0] + offs[0];
      double y = get<std::int32_t>(p + 4) * scale[1] + offs[1];
      double z = get<std::int32_t>(p + 8) * scale[2] + offs[2];
      cloud.add_world(x, y, z);
      intensity->data.push_back(get<std::uint16_t>(p + 12));
      label->data.push_back(ext ? static_cast<std::uint8_t>(p[16]) : (static_cast<std::uint8_t>(p[15]) & 0x1f));
      scan_id->data.push_back(get<std::uint16_t>(p + (ext ? 20 : 18)));
      if (rgb)
        for (int c = 0; c < 3; ++c) rgb->data.push_back(get<std::uint16_t>(p + rgb_at + 2 * c) / 257.f);  // 16 → 8 bit
    }
    r.consume(have * rec_len);
    k += have;
    hand_on_points(cloud, opt);
  }
  return cloud;
}

}  // namespace roomtrace::io
