#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include "pipeline/core/error.hpp"
#include "pipeline/preprocess/voxel.hpp"

using namespace roomtrace;

namespace {
PointCloud random_cloud(std::size_t n, double extent, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, extent);
  PointCloud c;
  c.set_offset({1000, 2000, 0});
  for (std::size_t i = 0; i < n; ++i) c.add_world(1000 + u(rng), 2000 + u(rng), u(rng));
  c.attribute("label");
  for (std::size_t i = 0; i < n; ++i) c.find("label")->data[i] = static_cast<float>(i % 5);
  return c;
}
std::tuple<long, long, long> voxel_of(const PointCloud& c, std::size_t i, double v, const Vec3d& lo) {
  Vec3d w = c.world(i);
  return {std::lround(std::floor((w[0] - lo[0]) / v)), std::lround(std::floor((w[1] - lo[1]) / v)),
          std::lround(std::floor((w[2] - lo[2]) / v))};
}
}  // namespace

TEST(Voxel, ExactlyOnePointPerOccupiedVoxel) {
  PointCloud c = random_cloud(200000, 3.0, 1);
  VoxelOptions o;
  o.voxel_size = 0.1;
  auto lo = c.bounds().first;
  std::set<std::tuple<long, long, long>> occupied;
  for (std::size_t i = 0; i < c.size(); ++i) occupied.insert(voxel_of(c, i, 0.1, lo));
  auto idx = voxel_select(c, o);
  EXPECT_TRUE(std::is_sorted(idx.begin(), idx.end()));
  std::set<std::tuple<long, long, long>> kept;
  for (auto i : idx) EXPECT_TRUE(kept.insert(voxel_of(c, i, 0.1, lo)).second) << "two points in one voxel";
  EXPECT_EQ(kept, occupied);
  PointCloud r = voxel_reduce(c, o);
  EXPECT_EQ(r.size(), occupied.size());
  EXPECT_EQ(r.find("label")->data.size(), r.size());
}

TEST(Voxel, SameSeedSamePointsOtherSeedOthers) {
  PointCloud c = random_cloud(50000, 2.0, 2);
  VoxelOptions o;
  o.voxel_size = 0.2;
  auto a = voxel_select(c, o), b = voxel_select(c, o);
  EXPECT_EQ(a, b);
  o.random_seed = 99;
  EXPECT_NE(a, voxel_select(c, o));
}

// The reducer a job's ingest pass feeds: chunks of any size, in any order, give the points
// one pass over the whole cloud keeps (a voxel's winner depends on the indices alone).
TEST(Voxel, ReducerFedChunksInAnyOrderKeepsTheSamePoints) {
  PointCloud c = random_cloud(120000, 2.5, 3);
  VoxelOptions o;
  o.voxel_size = 0.1;
  const std::vector<std::size_t> whole = voxel_select(c, o);
  const CloudPoints src(c);
  for (std::size_t step : {std::size_t{1000}, std::size_t{33333}}) {
    VoxelReducer r(src, o);
    std::vector<PointChunk> chunks;
    for (std::size_t a = 0; a < c.size(); a += step) chunks.push_back({a, std::min(step, c.size() - a), -1, c.local(a)});
    std::reverse(chunks.begin(), chunks.end());
    for (const PointChunk& k : chunks) r.add(k);
    const ReducedPoints got = r.finish();
    EXPECT_EQ(got.index, whole) << step;
    ASSERT_EQ(got.xyz.size(), 3 * whole.size());
    for (std::size_t k = 0; k < whole.size(); k += 97) EXPECT_EQ(got.xyz[3 * k], c.local(whole[k])[0]);
    EXPECT_TRUE(r.finish().index.empty());  // handed out once
  }
}

TEST(Voxel, PickIsUniformWithinAVoxel) {
  // Four points in one voxel: over 4000 seeds each is chosen about 1000 times.
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (double x : {0.01, 0.03, 0.05, 0.07}) c.add_world(x, 0.01, 0.01);
  std::map<std::size_t, int> hits;
  VoxelOptions o;
  o.voxel_size = 1.0;
  for (int s = 0; s < 4000; ++s) {
    o.random_seed = s;
    auto idx = voxel_select(c, o);
    ASSERT_EQ(idx.size(), 1u);
    ++hits[idx[0]];
  }
  double chi2 = 0;
  for (std::size_t i = 0; i < 4; ++i) chi2 += std::pow(hits[i] - 1000.0, 2) / 1000.0;
  EXPECT_LT(chi2, 16.27);  // p = 0.001 for 3 degrees of freedom
}

TEST(Voxel, CentreModeSnapsToTheLattice) {
  PointCloud c = random_cloud(20000, 1.0, 3);
  VoxelOptions o;
  o.voxel_size = 0.1;
  o.pick = VoxelOptions::Pick::centre;
  PointCloud r = voxel_reduce(c, o);
  const float* mn = r.local(0);
  (void)mn;
  auto lo = c.bounds().first;
  for (std::size_t i = 0; i < r.size(); ++i) {
    Vec3d w = r.world(i);
    for (int k = 0; k < 3; ++k) {
      double f = (w[k] - lo[k]) / 0.1 - 0.5;
      EXPECT_NEAR(f, std::round(f), 1e-3);
    }
  }
}

TEST(Voxel, OptionsAreChecked) {
  VoxelOptions o;
  EXPECT_NO_THROW(o.check());
  o.voxel_size = 0;
  try {
    o.check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("VoxelOptions.voxel_size"), std::string::npos);
  }
}

TEST(OccupancyGrid, MarksVoxelsOfPointsAndRefusesHugeGrids) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  c.add_world(0, 0, 0);
  c.add_world(1.0, 2.0, 0.5);
  OccupancyGrid g = OccupancyGrid::build(c, 0.1);
  EXPECT_EQ(g.count(), 2u);
  EXPECT_TRUE(g.occupied_local(1.0f, 2.0f, 0.5f));
  EXPECT_TRUE(g.occupied_local(0.01f, 0.01f, 0.01f));
  EXPECT_FALSE(g.occupied_local(0.5f, 0.5f, 0.25f));
  EXPECT_FALSE(g.occupied(-1, 0, 0));
  c.add_world(5000, 5000, 100);
  try {
    OccupancyGrid::build(c, 0.01, 1ull << 30);
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("MiB"), std::string::npos);
  }
}

TEST(OccupancyGrid, DilatedGrowsEachVoxelByItsSixNeighbours) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  c.add_world(0, 0, 0);
  c.add_world(1.0, 1.0, 1.0);
  const OccupancyGrid g = OccupancyGrid::build(c, 0.1);
  const OccupancyGrid d = g.dilated();
  EXPECT_EQ(d.count(), 14u);
  const std::int64_t i = g.index(1.0, 0), j = g.index(1.0, 1), k = g.index(1.0, 2);
  for (int a = -1; a <= 1; a += 2) {
    EXPECT_TRUE(d.occupied(i + a, j, k));
    EXPECT_TRUE(d.occupied(i, j + a, k));
    EXPECT_TRUE(d.occupied(i, j, k + a));
    EXPECT_FALSE(g.occupied(i + a, j, k));
  }
  EXPECT_FALSE(d.occupied(i + 1, j + 1, k));  // not the diagonals
  EXPECT_EQ(g.count(), 2u);
}

TEST(OccupancyGrid, RegionsAreOccupiedExactlyWhereAVoxelIsAndFollowTheGrownGrid) {
  // 10 cm voxels over 8 m: regions of 32 voxels (3.2 m) a side, 3 x 1 x 1 of them.
  PointCloud c;
  c.set_offset({0, 0, 0});
  c.add_world(0, 0, 0);
  c.add_world(8.0, 0.5, 0.5);
  OccupancyGrid g = OccupancyGrid::build(c, 0.1);
  const int R = OccupancyGrid::kRegionBits;
  const std::int64_t far = g.index(8.0, 0) >> R, mid = g.index(4.0, 0) >> R;
  ASSERT_EQ(far, 2);
  EXPECT_TRUE(g.region(mid, 0, 0));  // not summarised yet: every region may hold a voxel
  g.summarise();
  EXPECT_TRUE(g.region(0, 0, 0));
  EXPECT_TRUE(g.region(far, 0, 0));
  EXPECT_FALSE(g.region(mid, 0, 0));  // 3.2 m of air a ray may skip
  // The voxel at 0 lies on the grid's first row (padded by one voxel): grown, it reaches no
  // other region; the grown grid's regions are its own.
  const OccupancyGrid d = g.dilated();
  EXPECT_TRUE(d.region(0, 0, 0));
  EXPECT_FALSE(d.region(mid, 0, 0));
  EXPECT_TRUE(d.region(far, 0, 0));
}
