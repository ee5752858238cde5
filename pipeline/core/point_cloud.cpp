#include "pipeline/core/point_cloud.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace roomtrace {

void PointCloud::set_offset(const Vec3d& o) {
  if (offset_set_ && !xyz_.empty() && o != offset_)
    throw std::logic_error("PointCloud::set_offset after points were added");
  offset_ = o;
  offset_set_ = true;
}

void PointCloud::set_offset_from(double x, double y, double z) {
  offset_ = {std::round(x), std::round(y), std::round(z)};
  offset_set_ = true;
}

namespace {
// Large clouds fault in 4 KiB pages one by one (most of a binary read's time on a VM);
// asking for transparent huge pages cuts the faults 512-fold where THP is "madvise".
void prefer_huge_pages(void* p, std::size_t bytes) {
  if (bytes < (8u << 20)) return;
  const std::uintptr_t huge = 2u << 20;
  std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(p) + huge - 1) & ~(huge - 1);
  std::uintptr_t e = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(huge - 1);
  if (e > b) ::madvise(reinterpret_cast<void*>(b), e - b, MADV_HUGEPAGE);
}
}  // namespace

void PointCloud::reserve(std::size_t n) {
  xyz_.reserve(3 * n);
  prefer_huge_pages(xyz_.data(), xyz_.capacity() * sizeof(float));
  for (auto& a : attrs_) {
    a.data.reserve(a.components * n);
    prefer_huge_pages(a.data.data(), a.data.capacity() * sizeof(float));
  }
}

Attribute* PointCloud::find(const std::string& name) {
  for (auto& a : attrs_)
    if (a.name == name) return &a;
  return nullptr;
}
const Attribute* PointCloud::find(const std::string& name) const {
  return const_cast<PointCloud*>(this)->find(name);
}

int PointCloud::index_of(const std::string& name) const {
  for (std::size_t i = 0; i < attrs_.size(); ++i)
    if (attrs_[i].name == name) return static_cast<int>(i);
  return -1;
}

Attribute& PointCloud::attribute(const std::string& name, int components) {
  if (Attribute* a = find(name)) return *a;
  attrs_.push_back(Attribute{name, components, std::vector<float>(components * size(), 0.f)});
  return attrs_.back();
}

PointCloud PointCloud::subset(const std::vector<std::size_t>& idx) const {
  PointCloud out;
  out.offset_ = offset_;
  out.offset_set_ = offset_set_;
  out.origin = origin;
  out.xyz_.resize(3 * idx.size());
  for (std::size_t k = 0; k < idx.size(); ++k)
    std::copy_n(&xyz_[3 * idx[k]], 3, &out.xyz_[3 * k]);
  for (const auto& a : attrs_) {
    Attribute b{a.name, a.components, std::vector<float>(a.components * idx.size())};
    for (std::size_t k = 0; k < idx.size(); ++k)
      std::copy_n(&a.data[a.components * idx[k]], a.components, &b.data[a.components * k]);
    out.attrs_.push_back(std::move(b));
  }
  if (!scan_starts.empty() && !find("scan_id")) {
    Attribute b{"scan_id", 1, std::vector<float>(idx.size())};
    for (std::size_t k = 0; k < idx.size(); ++k) b.data[k] = static_cast<float>(scan_of(idx[k]));
    out.attrs_.push_back(std::move(b));
  }
  return out;
}

int PointCloud::scan_of(std::size_t i) const {
  if (const Attribute* a = find("scan_id")) return static_cast<int>(a->data[i]);
  if (scan_starts.empty()) return 0;
  return static_cast<int>(std::upper_bound(scan_starts.begin(), scan_starts.end(), i) - scan_starts.begin()) - 1;
}

void PointCloud::append(const PointCloud& o) {
  if (!offset_set_) {
    offset_ = o.offset_;
    offset_set_ = true;
  }
  const std::size_t n0 = size(), n1 = o.size();
  const double dx = o.offset_[0] - offset_[0], dy = o.offset_[1] - offset_[1], dz = o.offset_[2] - offset_[2];
  xyz_.reserve(xyz_.size() + 3 * n1);
  for (std::size_t i = 0; i < n1; ++i) {
    const float* p = o.local(i);
    xyz_.push_back(static_cast<float>(p[0] + dx));
    xyz_.push_back(static_cast<float>(p[1] + dy));
    xyz_.push_back(static_cast<float>(p[2] + dz));
  }
  for (const auto& b : o.attrs_) {
    if (!find(b.name)) attrs_.push_back(Attribute{b.name, b.components, std::vector<float>(b.components * n0, 0.f)});
  }
  for (auto& a : attrs_) {
    const Attribute* b = o.find(a.name);
    if (b && b->components == a.components)
      a.data.insert(a.data.end(), b->data.begin(), b->data.end());
    else
      a.data.resize(a.components * (n0 + n1), 0.f);
  }
}

std::pair<Vec3d, Vec3d> PointCloud::bounds() const {
  if (empty()) return {{0, 0, 0}, {0, 0, 0}};
  float lo[3], hi[3];
  for (int k = 0; k < 3; ++k) lo[k] = hi[k] = xyz_[k];
  for (std::size_t i = 0; i < xyz_.size(); i += 3)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], xyz_[i + k]);
      hi[k] = std::max(hi[k], xyz_[i + k]);
    }
  return {{offset_[0] + lo[0], offset_[1] + lo[1], offset_[2] + lo[2]},
          {offset_[0] + hi[0], offset_[1] + hi[1], offset_[2] + hi[2]}};
}

}  // namespace roomtrace
