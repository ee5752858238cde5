// Plane detection: RHT vs our RANSAC vs CGAL's Efficient RANSAC (normal estimation counted).
//   build/bin/bench_planes [sizes=1000000,5000000] [methods=rht,ransac,cgal]
// Generates office and basement at a fine angular step, draws random subsets of each size,
// and prints time, planes and the recall of the structural surfaces (walls, floor, ceiling
// matched within 1 deg and 2 cm). Medians of 3 runs for ours, 1 run for CGAL.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Shape_detection/Efficient_RANSAC.h>
#include <CGAL/pca_estimate_normals.h>
#include <CGAL/property_map.h>

#include <malloc.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/planes/planes.hpp"
#include "pipeline/synth/synth.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Pwn = std::pair<K::Point_3, K::Vector_3>;
using PwnVec = std::vector<Pwn>;
using Traits = CGAL::Shape_detection::Efficient_RANSAC_traits<K, PwnVec, CGAL::First_of_pair_property_map<Pwn>,
                                                              CGAL::Second_of_pair_property_map<Pwn>>;
using ERansac = CGAL::Shape_detection::Efficient_RANSAC<Traits>;
using CPlane = CGAL::Shape_detection::Plane<Traits>;

struct Det {
  Eigen::Vector3d n;
  double d;
  std::size_t count;
};
struct Truth {
  Eigen::Vector3d n, c;
};

double recall(const std::vector<Det>& det, const std::vector<Truth>& truth) {
  int hit = 0;
  for (auto& t : truth) {
    for (auto& p : det) {
      double a = std::acos(std::min(1.0, std::fabs(p.n.dot(t.n)))) * 180 / M_PI, o = std::fabs(p.n.dot(t.c) + p.d);
      if (a <= 1.0 && o <= 0.02) { ++hit; break; }
    }
  }
  return double(hit) / truth.size();
}

std::vector<Truth> structural(const json& t) {
  std::vector<Truth> out;
  for (auto& r : t["rooms"]) {
    Eigen::Vector2d cen(0, 0);
    for (auto& q : r["polygon"]) cen += Eigen::Vector2d(q[0], q[1]);
    cen /= static_cast<double>(r["polygon"].size());
    for (auto& w : r["walls"]) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (auto& q : w["corners"]) c += Eigen::Vector3d(q[0], q[1], q[2]) / 4;
      out.push_back({Eigen::Vector3d(w["plane"]["normal"][0], w["plane"]["normal"][1], w["plane"]["normal"][2]), c});
    }
    out.push_back({{0, 0, 1}, {cen.x(), cen.y(), r["floor_z"].get<double>()}});
    out.push_back({{0, 0, -1}, {cen.x(), cen.y(), r["ceiling_z"].get<double>()}});
  }
  return out;
}

std::vector<Det> ours(const PlanesResult& r) {
  std::vector<Det> d;
  for (auto& p : r.planes) d.push_back({Eigen::Vector3d(p.normal[0], p.normal[1], p.normal[2]), p.d, p.inliers.size()});
  return d;
}

template <class F>
double median3(F&& f) {
  double t[3];
  for (double& x : t) {
    double t0 = now_seconds();
    f();
    x = now_seconds() - t0;
  }
  std::sort(t, t + 3);
  return t[1];
}
}  // namespace

int main(int argc, char** argv) {
  mallopt(M_MMAP_THRESHOLD, 512 << 20);  // as the roomtrace CLI does
  mallopt(M_TRIM_THRESHOLD, 1024 << 20);
  std::vector<std::size_t> sizes = {1000000, 5000000};
  if (argc > 1) {
    sizes.clear();
    std::stringstream ss(argv[1]);
    for (std::string s; std::getline(ss, s, ',');) sizes.push_back(std::stoull(s));
  }
  const std::string methods = argc > 2 ? argv[2] : "rht,ransac,cgal";
  auto want = [&](const char* m) { return ("," + methods + ",").find("," + std::string(m) + ",") != std::string::npos; };
  std::printf("%-9s %9s  %-14s %8s %7s %7s\n", "scene", "points", "method", "time_s", "planes", "recall");
  for (const char* preset : {"office", "basement"}) {
    const std::string dir = (std::filesystem::temp_directory_path() / ("roomtrace_bench_" + std::string(preset))).string();
    SynthOptions so;
    so.preset = preset;
    so.step_deg = 0.07;  // about 7.4 M points per scan
    so.cell = 0.2;
    run_synth(so, dir);
    std::ifstream in(dir + "/truth.json");
    const std::vector<Truth> truth = structural(json::parse(in));
    io::Manifest m = io::load_manifest(dir + "/scans.json");
    PointCloud all;
    for (auto& s : io::read_inputs({}, &m)) all.append(s.cloud);
    for (std::size_t n : sizes) {
      if (n > all.size()) n = all.size();
      std::vector<std::size_t> idx(all.size());
      for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
      std::mt19937_64 rng(7);
      std::shuffle(idx.begin(), idx.end(), rng);
      idx.resize(n);
      std::sort(idx.begin(), idx.end());
      PointCloud c = all.subset(idx);
      PlanesResult r;
      if (want("rht")) {
        const double t = median3([&] { r = detect_planes_rht(c, RhtOptions{}); });
        std::string rej;
        for (auto& [why, k] : r.summary.rejected) rej += " " + why + " " + std::to_string(k);
        std::printf("%-9s %9zu  %-14s %8.3f %7zu %7.2f   (%lld triples, %d candidates, rejected:%s)\n", preset, n, "rht", t, r.planes.size(),
                    recall(ours(r), truth), static_cast<long long>(r.summary.iterations), r.summary.candidates, rej.empty() ? " none" : rej.c_str());
      }
      if (want("ransac")) {
        const double t = median3([&] { r = detect_planes_ransac(c, RansacOptions{}); });
        std::printf("%-9s %9zu  %-14s %8.3f %7zu %7.2f\n", preset, n, "ransac", t, r.planes.size(), recall(ours(r), truth));
      }
      if (!want("cgal")) continue;
      // CGAL Efficient RANSAC, with the normal estimation it needs.
      double t0 = now_seconds();
      PwnVec pts;
      pts.reserve(n);
      for (std::size_t i = 0; i < c.size(); ++i) {
        Vec3d w = c.world(i);
        pts.emplace_back(K::Point_3(w[0], w[1], w[2]), K::Vector_3(0, 0, 0));
      }
      CGAL::pca_estimate_normals<CGAL::Sequential_tag>(
          pts, 12, CGAL::parameters::point_map(CGAL::First_of_pair_property_map<Pwn>()).normal_map(CGAL::Second_of_pair_property_map<Pwn>()));
      const double t_normals = now_seconds() - t0;
      ERansac er;
      er.set_input(pts);
      er.add_shape_factory<CPlane>();
      ERansac::Parameters prm;
      prm.probability = 0.05;
      prm.min_points = 150;
      prm.epsilon = 0.02;
      prm.cluster_epsilon = 0.08;
      prm.normal_threshold = 0.9;
      er.detect(prm);
      std::vector<Det> cd;
      for (auto& s : er.shapes())
        if (auto* p = dynamic_cast<CPlane*>(s.get())) {
          K::Vector_3 nn = p->plane_normal();
          Eigen::Vector3d e(nn.x(), nn.y(), nn.z());
          const double len = e.norm();
          cd.push_back({e / len, p->d() / len, p->indices_of_assigned_points().size()});
        }
      const double t_cgal = now_seconds() - t0;
      std::printf("%-9s %9zu  %-14s %8.3f %7zu %7.2f   (normals %.3f s)\n", preset, n, "cgal_eransac", t_cgal, cd.size(), recall(cd, truth), t_normals);
      std::fflush(stdout);
    }
    std::filesystem::remove_all(dir);
  }
  std::printf("peak RSS %.0f MB\n", peak_rss_mb());
  return 0;
}
