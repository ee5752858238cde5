// The ingest stage on made-up rooms: spacing and noise measured, up found and the cloud
// leveled, clouds that cannot hold a room refused with the measured figures.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "pipeline/core/error.hpp"
#include "pipeline/ingest/ingest.hpp"

using namespace roomtrace;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {
// A closed box room sw × sd × h sampled on a square grid of `step`, Gaussian noise `sigma`
// along each face's normal, plus a table top 0.75 m over the floor; every point mapped
// by R (about the world origin) and scaled by `scale`.
PointCloud box_room(double step, double sigma, const Matrix3d& R = Matrix3d::Identity(), double scale = 1, double sw = 4, double sd = 3,
                    double h = 2.6, bool furniture = true) {
  std::mt19937_64 g(5);
  std::normal_distribution<double> nz(0, sigma);
  PointCloud c;
  auto add = [&](const Vector3d& p) {
    const Vector3d q = scale * (R * p);
    c.add_world(q.x(), q.y(), q.z());
  };
  auto face = [&](const Vector3d& o, const Vector3d& u, const Vector3d& v, double lu, double lv) {
    const Vector3d n = u.cross(v).normalized();
    for (double a = 0; a <= lu; a += step)
      for (double b = 0; b <= lv; b += step) add(o + a * u + b * v + (sigma > 0 ? nz(g) : 0.0) * n);
  };
  const Vector3d X = Vector3d::UnitX(), Y = Vector3d::UnitY(), Z = Vector3d::UnitZ();
  face({-sw / 2, -sd / 2, 0}, X, Y, sw, sd);          // floor
  face({-sw / 2, -sd / 2, h}, X, Y, sw, sd);          // ceiling
  face({-sw / 2, -sd / 2, 0}, X, Z, sw, h);           // walls
  face({-sw / 2, sd / 2, 0}, X, Z, sw, h);
  face({-sw / 2, -sd / 2, 0}, Y, Z, sd, h);
  face({sw / 2, -sd / 2, 0}, Y, Z, sd, h);
  if (furniture) {
    face({-1.0, -0.5, 0.75}, X, Y, 1.6, 0.8);  // a table
    face({-1.0, 0.8, 1.0}, X, Y, 0.8, 0.5);    // a cabinet top
  }
  return c;
}
}  // namespace

TEST(Ingest, MeasuresSpacingAndNoise) {
  for (double step : {0.01, 0.03, 0.06}) {
    PointCloud c = box_room(step, 0.004);
    std::vector<std::optional<Vec3d>> o{Vec3d{0, 0, 1.4}};
    IngestResult r = ingest_cloud(c, o, "box", IngestOptions{});
    // Grid spacing is `step`; noise along the normal moves neighbours a little farther apart.
    EXPECT_NEAR(r.measures.spacing, step, 0.15 * step) << step;
    EXPECT_NEAR(r.measures.noise, 0.004, 0.0015) << step;
    EXPECT_FALSE(r.frame.leveled) << step;
    EXPECT_TRUE(r.frame.found) << step;
    EXPECT_NEAR(r.frame.separation, 2.6, 0.15) << step;
  }
}

// A camera frame (x right, y down, z forward): up is -y; leveled, the floor is at the
// bottom (z from 0 to 2.6 around the world origin's rotation), the origin moves along.
TEST(Ingest, CameraFrameIsLeveled) {
  Matrix3d cam;  // world (z up) -> camera: x -> x, z (up) -> -y, y (forward) -> z
  cam << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Vector3d eye = cam * Vector3d(0.3, -1.2, 1.4);
  PointCloud all = box_room(0.02, 0.002, cam), c;
  for (std::size_t i = 0; i < all.size(); ++i) {  // a camera sees what is in front of it
    const Vec3d p = all.world(i);
    if (p[2] > eye.z() + 0.3) c.add_world(p[0], p[1], p[2]);
  }
  std::vector<std::optional<Vec3d>> o{Vec3d{eye.x(), eye.y(), eye.z()}};
  IngestResult r = ingest_cloud(c, o, "camera", IngestOptions{});
  ASSERT_TRUE(r.frame.leveled);
  EXPECT_NEAR(r.frame.up[1], -1, 1e-3);
  EXPECT_NEAR(r.frame.tilt_deg, 90, 0.1);
  auto [lo, hi] = c.bounds();
  EXPECT_NEAR(hi[2] - lo[2], 2.6, 0.03);
  // Heights relative to the floor as in the made-up room: the eye 1.4 m over it.
  EXPECT_NEAR((*o[0])[2] - lo[2], 1.4, 0.03);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings[0].find("leveled"), std::string::npos);
}

// Up along -x, tilted 20° about x (no axis prior applies): the floor/ceiling pair is the
// largest (a 5 × 4 m room 2.6 m high) and the sign comes from the furniture tops.
TEST(Ingest, UpSignFromFurniture) {
  Matrix3d R = Eigen::AngleAxisd(-M_PI / 2, Vector3d::UnitY()).toRotationMatrix();  // z -> x... up becomes +x or -x
  R = Eigen::AngleAxisd(20 * M_PI / 180, Vector3d::UnitX()).toRotationMatrix() * R;
  PointCloud c = box_room(0.02, 0.002, R, 1, 5, 4);
  std::vector<std::optional<Vec3d>> o{std::nullopt};
  IngestResult r = ingest_cloud(c, o, "tilted", IngestOptions{});
  const Vector3d up_true = R * Vector3d::UnitZ();
  ASSERT_TRUE(r.frame.leveled);
  EXPECT_GT(Vector3d(r.frame.up[0], r.frame.up[1], r.frame.up[2]).dot(up_true), std::cos(1 * M_PI / 180)) << r.frame.how;
  EXPECT_NE(r.frame.how.find("furniture"), std::string::npos) << r.frame.how;
}

// Slightly off level (0.5°): left as it is.
TEST(Ingest, NearlyLevelStays) {
  PointCloud c = box_room(0.02, 0.002, Eigen::AngleAxisd(0.5 * M_PI / 180, Vector3d::UnitX()).toRotationMatrix());
  const float before = c.local(1000)[1];
  std::vector<std::optional<Vec3d>> o{Vec3d{0, 0, 1.4}};
  IngestResult r = ingest_cloud(c, o, "level", IngestOptions{});
  EXPECT_FALSE(r.frame.leveled);
  EXPECT_NEAR(r.frame.tilt_deg, 0.5, 0.2);
  EXPECT_EQ(c.local(1000)[1], before);
}

TEST(Ingest, MillimetresReadAsMetresAreRefused) {
  PointCloud c = box_room(0.05, 0, Matrix3d::Identity(), 1000);  // a 4,000 m room
  std::vector<std::optional<Vec3d>> o{std::nullopt};
  try {
    ingest_cloud(c, o, "mm.ply", IngestOptions{});
    FAIL() << "a 4 km room was accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("mm.ply"), std::string::npos) << m;
    EXPECT_NE(m.find("units"), std::string::npos) << m;
    EXPECT_NE(m.find("4000"), std::string::npos) << m;
  }
}

TEST(Ingest, TooSparseAndTooSmallSaySo) {
  std::vector<std::optional<Vec3d>> o{std::nullopt};
  PointCloud sparse = box_room(0.3, 0);
  try {
    ingest_cloud(sparse, o, "sparse.ply", IngestOptions{});
    FAIL() << "a cloud with 30 cm spacing was accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("too sparse"), std::string::npos) << m;
    EXPECT_NE(m.find("0.300 m"), std::string::npos) << m;  // the measured spacing
  }
  PointCloud small = box_room(0.01, 0, Matrix3d::Identity(), 1, 0.6, 0.5, 0.8, false);  // a box, not a room
  try {
    ingest_cloud(small, o, "box.ply", IngestOptions{});
    FAIL() << "a 0.6 m box was accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("too small"), std::string::npos) << m;
    EXPECT_NE(m.find("0.60 × 0.50 × 0.80 m"), std::string::npos) << m;
    EXPECT_NE(m.find("spacing 0.010 m"), std::string::npos) << m;
  }
}
