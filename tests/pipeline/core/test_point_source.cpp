#include "pipeline/core/point_source.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "pipeline/core/error.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/job/job.hpp"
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

namespace {
// Three binary PLY scans (one of 1.3 M points: chunks within a scan; a NaN point dropped) and
// a manifest placing the last one by a scanner pose in cm (the readers' transform, then the
// re-basing to the first scan's offset).
roomtrace::JobInputs replay_scene(rt_test::TempDir& d, int big = 1300000) {
  const int sizes[3] = {big, 20011, 30007};
  for (int k = 0; k < 3; ++k) {
    PointCloud c;
    c.set_offset({1000.0 * k + 3, 50, 0});
    for (int i = 0; i < sizes[k]; ++i)
      c.add_world(1000.0 * k + 3 + 0.0013 * (i % 4001), 50 + 0.37 * k + std::sin(0.001 * i), 0.5 * k + 1e-6 * i);
    if (k == 1) c.add_world(std::nan(""), 0, 0);
    io::write_ply(d.file("s" + std::to_string(k) + ".ply"), c);
  }
  std::ofstream(d.file("scans.json")) << R"({"units": "cm", "scans": [{"file": "s0.ply"}, {"file": "s1.ply", "origin": [1, 2, 3]},
    {"file": "s2.ply", "frame": "scanner", "pose": {"position": [120, -40, 150], "rotation_quat_wxyz": [0.96, 0, 0.05, 0.27]}}]})";
  roomtrace::JobInputs in;
  in.manifest = d.file("scans.json");
  return in;
}

struct Seen {
  std::vector<std::array<std::size_t, 3>> chunks;  // first, n, scan
  std::vector<float> xyz;
};
Seen replay_of(const PointSource& s) {
  Seen r;
  s.for_each([&](const PointChunk& c) {
    r.chunks.push_back({c.first, c.n, static_cast<std::size_t>(c.scan)});
    r.xyz.insert(r.xyz.end(), c.xyz, c.xyz + 3 * c.n);
  });
  return r;
}
bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), 4 * a.size()) == 0;
}
}  // namespace

// Replayed from the inputs, every pass sees the spill's points: the same chunks, scans,
// floats (bit for bit), bounds and fetches, before and after a rotation.
TEST(PointSource, ReplayedInputsYieldExactlyTheSpilledPoints) {
  rt_test::TempDir d;
  const JobInputs in = replay_scene(d);
  ASSERT_TRUE(inputs_replay_fast(in));
  SpilledInputs sp = spill_inputs(in, d.file("points.spill"));
  SpilledInputs re = replay_inputs(in);
  EXPECT_EQ(re.files, sp.files);
  EXPECT_EQ(re.warnings, sp.warnings);
  ASSERT_EQ(re.origins.size(), sp.origins.size());
  for (std::size_t k = 0; k < re.origins.size(); ++k) EXPECT_EQ(re.origins[k], sp.origins[k]);
  EXPECT_EQ(re.points->size(), sp.points->size());
  EXPECT_EQ(re.points->scan_starts(), sp.points->scan_starts());
  EXPECT_EQ(re.points->offset(), sp.points->offset());
  const std::vector<std::size_t> idx{0, 1299999, 1300000, 1320010, 1320011, sp.points->size() - 1, 5};
  // The points of a sample kept by the first pass (ingest's fetch), served without a pass.
  SpilledInputs kept = replay_inputs(in, {}, {5, 0, 1299999, 1300000, 1320010, 1320011, sp.points->size() - 1, sp.points->size() + 7});
  for (int turn = 0; turn < 2; ++turn) {
    if (turn == 1) {  // leveled: a small tilt about x, as ingest sets it
      const double a = 0.03;
      const std::array<std::array<double, 3>, 3> R{{{1, 0, 0}, {0, std::cos(a), -std::sin(a)}, {0, std::sin(a), std::cos(a)}}};
      sp.points->set_rotation(R), re.points->set_rotation(R), kept.points->set_rotation(R);
    }
    EXPECT_TRUE(same_bits(kept.points->fetch(idx), sp.points->fetch(idx))) << "turn " << turn;
    const std::vector<std::size_t> more{3, 1299999};  // 3 was not kept: a pass
    EXPECT_TRUE(same_bits(kept.points->fetch(more), sp.points->fetch(more))) << "turn " << turn;
    const Seen a = replay_of(*sp.points), b = replay_of(*re.points);
    EXPECT_GT(a.chunks.size(), 3u);  // the large scan in more than one chunk
    EXPECT_EQ(b.chunks, a.chunks);
    EXPECT_TRUE(same_bits(b.xyz, a.xyz)) << "turn " << turn;
    EXPECT_TRUE(same_bits(replay_of(*re.points).xyz, a.xyz));  // and again
    const auto [lo_a, hi_a] = sp.points->bounds_local();
    const auto [lo_b, hi_b] = re.points->bounds_local();
    EXPECT_EQ(lo_b, lo_a);
    EXPECT_EQ(hi_b, hi_a);
    EXPECT_TRUE(same_bits(re.points->fetch(idx), sp.points->fetch(idx)));
  }
  // The kept sample is served from memory: with a scan truncated, fetching it still works,
  // while an index not kept needs a pass, which refuses the changed scan.
  std::filesystem::resize_file(d.file("s2.ply"), std::filesystem::file_size(d.file("s2.ply")) - 1200);
  EXPECT_TRUE(same_bits(kept.points->fetch(idx), sp.points->fetch(idx)));
  EXPECT_THROW(kept.points->fetch({3}), InputError);
}

// A scan file changed, replaced or truncated after the first pass fails the next pass with
// an InputError naming it, before any of its points are handed on.
TEST(PointSource, ReplayedInputsRefuseAScanChangedBetweenPasses) {
  rt_test::TempDir d;
  const JobInputs in = replay_scene(d, 5000);
  const std::string s1 = d.file("s1.ply");
  auto fails_naming = [&](const RotatablePoints& p, const std::string& file) {
    int scan1_chunks = 0;
    try {
      p.for_each([&](const PointChunk& c) { scan1_chunks += c.scan == 1; });
      ADD_FAILURE() << "no error for " << file;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
    }
    EXPECT_EQ(scan1_chunks, 0);
  };
  const std::string original = [&] {
    std::ifstream f(s1, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }();
  auto write = [&](const std::string& bytes) { std::ofstream(s1, std::ios::binary | std::ios::trunc) << bytes; };
  {  // linked into another job's folder and unlinked again (the daemon's uploads): not a change
    SpilledInputs re = replay_inputs(in);
    const Seen first = replay_of(*re.points);
    std::filesystem::create_hard_link(s1, d.file("link.ply"));
    std::filesystem::remove(d.file("link.ply"));
    EXPECT_TRUE(same_bits(replay_of(*re.points).xyz, first.xyz));
  }
  {  // one coordinate's bits changed, same size
    SpilledInputs re = replay_inputs(in);
    replay_of(*re.points);
    std::string b = original;
    b[b.size() - 19] ^= 0x10;  // the last real point's y (the last record is the NaN one)
    write(b);
    fails_naming(*re.points, s1);
  }
  write(original);
  {  // the NaN point made a real one (same size) and the old modification time put back: one
     // point more than the first read found
    SpilledInputs re = replay_inputs(in);
    const auto when = std::filesystem::last_write_time(s1);
    std::string b = original;
    b.replace(b.size() - 12, 12, original.substr(original.size() - 24, 12));
    write(b);
    std::filesystem::last_write_time(s1, when);
    fails_naming(*re.points, s1);
  }
  write(original);
  {  // truncated
    SpilledInputs re = replay_inputs(in);
    write(original.substr(0, original.size() - 12 * 100));
    fails_naming(*re.points, s1);
  }
  write(original);
  {  // replaced by a copy (the same points, another file): also refused
    SpilledInputs re = replay_inputs(in);
    std::ofstream(d.file("copy.ply"), std::ios::binary) << original;
    std::filesystem::rename(d.file("copy.ply"), s1);
    fails_naming(*re.points, s1);
  }
}

// Binary scans are replayed; text and ASCII PLY scans are spilled.
TEST(PointSource, OnlyBinaryScansAreReplayed) {
  rt_test::TempDir d;
  PointCloud c;
  for (int i = 0; i < 200; ++i) c.add_world(0.01 * i, 0.02 * (i % 7), 1);
  io::write_ply(d.file("b.ply"), c);
  io::write_ply(d.file("a.ply"), c, {.binary = false});
  std::ofstream(d.file("t.xyz")) << "0 0 0\n1 0 0\n0 1 0\n";
  JobInputs in;
  in.files = {d.file("b.ply")};
  EXPECT_TRUE(inputs_replay_fast(in));
  in.files = {d.file("b.ply"), d.file("a.ply")};
  EXPECT_FALSE(inputs_replay_fast(in));
  in.files = {d.file("t.xyz"), d.file("b.ply")};
  EXPECT_FALSE(inputs_replay_fast(in));
}

// Binary PCD and LAS scans are replayed too, with the spill's points.
TEST(PointSource, ReplayedPcdAndLasScansYieldTheSpilledPoints) {
  rt_test::TempDir d;
  const int n = 3000;
  {
    std::string pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " + std::to_string(n) +
                      "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA binary\n";
    for (int i = 0; i < n; ++i) {
      const float p[3] = {0.01f * (i % 53), 0.02f * (i % 31), 0.001f * i};
      pcd.append(reinterpret_cast<const char*>(p), 12);
    }
    std::ofstream(d.file("a.pcd"), std::ios::binary) << pcd;
  }
  {  // LAS 1.2, point format 0: scaled integer coordinates
    std::string h(227, '\0');
    std::memcpy(&h[0], "LASF", 4);
    h[24] = 1, h[25] = 2;
    auto at = [&](int off, auto v) { std::memcpy(&h[off], &v, sizeof v); };
    at(94, static_cast<std::uint16_t>(227)), at(96, static_cast<std::uint32_t>(227)), at(100, static_cast<std::uint32_t>(0));
    h[104] = 0;
    at(105, static_cast<std::uint16_t>(20)), at(107, static_cast<std::uint32_t>(n));
    at(131, 0.001), at(139, 0.001), at(147, 0.001), at(155, 0.5), at(163, 0.25), at(171, 0.0);
    for (int i = 0; i < n; ++i) {
      std::string r(20, '\0');
      const std::int32_t x = 1234 + 7 * (i % 101), y = -5678 + 3 * (i % 37), z = 250 + i;
      std::memcpy(&r[0], &x, 4), std::memcpy(&r[4], &y, 4), std::memcpy(&r[8], &z, 4);
      h += r;
    }
    std::ofstream(d.file("b.las"), std::ios::binary) << h;
  }
  JobInputs in;
  in.files = {d.file("a.pcd"), d.file("b.las")};
  ASSERT_TRUE(inputs_replay_fast(in));
  SpilledInputs sp = spill_inputs(in, d.file("points.spill"));
  SpilledInputs re = replay_inputs(in);
  ASSERT_EQ(re.points->size(), 2u * n);
  EXPECT_EQ(re.points->scan_starts(), sp.points->scan_starts());
  EXPECT_EQ(re.points->offset(), sp.points->offset());
  const Seen a = replay_of(*sp.points), b = replay_of(*re.points);
  EXPECT_EQ(b.chunks, a.chunks);
  EXPECT_TRUE(same_bits(b.xyz, a.xyz));
}
