#include "pipeline/core/point_source.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "pipeline/preprocess/voxel.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

namespace {
PointCloud grid_scan(double x0, int n, double step) {
  PointCloud c;
  c.set_offset({10, 20, 0});
  for (int i = 0; i < n; ++i) c.add_world(10 + x0 + step * (i % 97), 20 + step * ((i / 97) % 89), step * (i / (97 * 89)));
  return c;
}
}  // namespace

TEST(PointSource, SpilledPointsReplayInOrderScanByScanAndTheFileGoes) {
  rt_test::TempDir d;
  const std::string path = d.file("points.spill");
  const PointCloud a = grid_scan(0, 30000, 0.013), b = grid_scan(0.5, 20000, 0.011);
  {
    SpilledPoints s(path, a.offset());
    s.add_scan(a.xyz().data(), a.size());
    s.add_scan(b.xyz().data(), b.size());
    s.finish();
    ASSERT_EQ(s.size(), a.size() + b.size());
    EXPECT_EQ(s.scan_starts(), (std::vector<std::size_t>{0, a.size()}));
    std::size_t next = 0;
    s.for_each([&](const PointChunk& c) {
      EXPECT_EQ(c.first, next);
      const PointCloud& src = c.scan == 0 ? a : b;
      const std::size_t base = c.scan == 0 ? 0 : a.size();
      EXPECT_LE(c.first + c.n - base, src.size());  // a chunk never spans two scans
      for (std::size_t j = 0; j < c.n; ++j)
        for (int k = 0; k < 3; ++k) ASSERT_EQ(c.xyz[3 * j + k], src.local(c.first + j - base)[k]);
      next += c.n;
    });
    EXPECT_EQ(next, s.size());
    const std::vector<float> got = s.fetch({a.size() + 7, 3, 3});
    EXPECT_EQ(got[0], b.local(7)[0]);
    EXPECT_EQ(got[4], a.local(3)[1]);
    EXPECT_EQ(got[7], a.local(3)[1]);
    // A quarter turn about z is applied as the points are replayed, bounds included.
    s.set_rotation({{{0, -1, 0}, {1, 0, 0}, {0, 0, 1}}});
    s.for_each([&](const PointChunk& c) {
      if (c.first != 0) return;
      EXPECT_FLOAT_EQ(c.xyz[3 * 5], -a.local(5)[1]);
      EXPECT_FLOAT_EQ(c.xyz[3 * 5 + 1], a.local(5)[0]);
    });
    float want_lo = 1e30f, want_hi = -1e30f;
    for (const PointCloud* c : {&a, &b})
      for (std::size_t i = 0; i < c->size(); ++i) want_lo = std::min(want_lo, -c->local(i)[1]), want_hi = std::max(want_hi, c->local(i)[0]);
    const auto [lo, hi] = s.bounds_local();
    EXPECT_EQ(lo[0], want_lo);
    EXPECT_EQ(hi[1], want_hi);
    EXPECT_TRUE(std::filesystem::exists(path));
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(PointSource, StreamedVoxelReductionPicksTheSamePointsAsTheCloudsOne) {
  rt_test::TempDir d;
  PointCloud a = grid_scan(0, 60000, 0.004), b = grid_scan(0.13, 50000, 0.005);
  PointCloud all = a;
  all.append(b);
  all.scan_starts = {0, a.size()};
  SpilledPoints s(d.file("p"), a.offset());
  s.add_scan(a.xyz().data(), a.size());
  s.add_scan(b.xyz().data(), b.size());
  s.finish();
  VoxelOptions o;
  o.random_seed = 9;
  const ReducedPoints r = voxel_reduce_stream(s, o);
  EXPECT_EQ(r.index, voxel_select(all, o));
  const PointCloud red = reduced_cloud(s, r), want = voxel_reduce(all, o);
  ASSERT_EQ(red.size(), want.size());
  EXPECT_EQ(red.xyz(), want.xyz());
  ASSERT_TRUE(red.find("scan_id") && want.find("scan_id"));
  EXPECT_EQ(red.find("scan_id")->data, want.find("scan_id")->data);
}
