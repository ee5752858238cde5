// roomtrace train -o FILE: retrains the opening SVM on candidates from generated scenes.
// Positives are candidates with IoU >= 0.5 against a true opening of the matched wall.
// Training seeds (1001 + k) are disjoint from the ones the tests use (< 1000).
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <random>

#include "cli/commands.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/room/room.hpp"
#include "pipeline/synth/synth.hpp"

namespace roomtrace::cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct CellRect {
  double x0, x1, y0, y1;
};
double iou(const CellRect& a, const Candidate& b) {
  const double ix = std::max(0.0, std::min(a.x1, double(b.x1)) - std::max(a.x0, double(b.x0)));
  const double iy = std::max(0.0, std::min(a.y1, double(b.y1)) - std::max(a.y0, double(b.y0)));
  const double inter = ix * iy, ua = (a.x1 - a.x0) * (a.y1 - a.y0) + double(b.x1 - b.x0) * (b.y1 - b.y0) - inter;
  return inter / std::max(ua, 1e-9);
}

// The generator's room as a RoomModel (for scenes whose room the pipeline cannot build yet:
// their walls still teach the SVM what openings look like).
RoomModel room_from_truth(const json& t) {
  RoomModel r;
  const json& tr = t["rooms"][0];
  r.floor_z = tr["floor_z"], r.ceiling_z = tr["ceiling_z"].get<double>();
  for (auto& p : tr["polygon"]) r.polygon.push_back({p[0].get<double>(), p[1].get<double>()});
  for (auto& w : tr["walls"]) {
    RoomSurface s;
    s.id = w["id"], s.kind = "wall", s.normal = w["plane"]["normal"], s.d = w["plane"]["d"];
    for (auto& c : w["corners"]) s.corners.push_back(c);
    r.surfaces.push_back(s);
  }
  for (const char* k : {"floor", "ceiling"}) {
    RoomSurface s;
    s.id = tr[k]["id"], s.kind = k, s.normal = tr[k]["plane"]["normal"], s.d = tr[k]["plane"]["d"];
    const double z = k[0] == 'f' ? *(&r.floor_z) : *r.ceiling_z;
    for (auto& p : r.polygon) s.corners.push_back({p[0], p[1], z});
    if (k[0] == 'c') std::reverse(s.corners.begin(), s.corners.end());
    r.surfaces.push_back(s);
  }
  return r;
}

}  // namespace

Run add_train(CLI::App& app) {
  struct Args {
    std::string out;
    std::uint64_t seed = 1;
    int scenes = 5;
    double step = 0.2;  // the presets' default, and a large hall small enough to learn from
    std::vector<std::string> presets = {"office", "seminar", "basement", "lshape", "skewed", "multiscan", "large"};
    // The same rooms as merged clouds (no origins, cropped, resampled): the other kind of scene.
    std::vector<std::string> merged_presets = {"office", "seminar", "basement", "multiscan"};
    double spacing = 0.06;
    int max_positives = 100;  // per scene: a merged room's few openings give hundreds of near-identical positives
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("train", "Retrain the opening SVM on generated scenes (reproducible)");
  sub->add_option("-o,--out", a->out, "model file to write (YAML), e.g. models/openings_svm.yml")->required();
  sub->add_option("--seed", a->seed, "seed of the negative sampling and the cross-validation split")->capture_default_str();
  sub->add_option("--scenes", a->scenes, "scenes per preset (seeds 1001, 1002, ...)")->capture_default_str();
  sub->add_option("--presets", a->presets, "presets to learn from")->capture_default_str();
  sub->add_option("--merged-presets", a->merged_presets, "presets to learn from as merged clouds (synth --merged); \"\" = none")
      ->capture_default_str();
  sub->add_option("--max-positives", a->max_positives, "positives kept per scene (seeded draw)")->check(CLI::Range(1, 100000))->capture_default_str();
  sub->add_option("--spacing", a->spacing, "spacing (m) of the merged clouds")->check(CLI::Range(0.005, 0.5))->capture_default_str();
  sub->add_option("--step", a->step, "scanner angular step (deg) of every generated scene; 0 = each preset's own (large: 0.05)")
      ->check(CLI::Range(0.0, 5.0))
      ->capture_default_str();
  return [a]() {
    const fs::path tmp = fs::temp_directory_path() / ("roomtrace-train-" + std::to_string(::getpid()));
    std::vector<std::array<float, kOpeningFeatures>> pos, neg;
    int used = 0;
    std::mt19937_64 rng(a->seed);
    std::vector<std::pair<std::string, bool>> kinds;
    for (const auto& p : a->presets) kinds.push_back({p, false});
    for (const auto& p : a->merged_presets)
      if (!p.empty()) kinds.push_back({p, true});
    for (const auto& [preset, merged] : kinds)
      for (int k = 0; k < a->scenes; ++k) {
        SynthOptions so;
        so.preset = preset, so.seed = 1001 + static_cast<std::uint64_t>(k), so.step_deg = a->step;
        so.merged = merged, so.spacing = a->spacing;
        const fs::path dir = tmp / (preset + (merged ? "_merged" : "") + std::to_string(so.seed));
        run_synth(so, dir.string());
        JobInputs in;
        in.manifest = (dir / "scans.json").string();
        auto scans = load_inputs(in);
        std::vector<std::optional<Vec3d>> origins;
        std::vector<Vec3d> known;
        for (auto& s : scans) {
          origins.push_back(s.cloud.origin);
          if (s.cloud.origin) known.push_back(*s.cloud.origin);
        }
        PointCloud all = merge_scans(scans);
        // The options `reconstruct` would run this cloud with (profile auto: measured spacing
        // and noise): a merged cloud resampled to 6 cm is labelled on 7 cm cells there, and
        // candidates from the laser profile's 2 cm grid (a sieve) taught the SVM walls it never sees.
        JobOptions jo;
        jo.ingest.level = false;  // the generator's frame is z-up, and its truth is in it
        {
          std::vector<std::optional<Vec3d>> lv = origins;
          const IngestResult ing = ingest_cloud(all, lv, dir.string(), jo.ingest);
          std::string why;
          apply_profile(pick_profile(ing.measures, why), jo, std::max(0.02, ing.measures.spacing));
          scale_to_spacing(ing.measures.spacing, jo);
          scale_to_extent(ing.measures.extent, jo);
          scale_to_noise(ing.measures.noise, jo);
        }
        PointCloud reduced = voxel_reduce(all, jo.voxel);
        const json truth = load_json_file((dir / "truth.json").string());
        RoomModel room;
        try {
          room = build_room(reduced, detect_planes_rht(reduced, jo.rht), known, jo.room);
        } catch (const RoomError& e) {
          std::cerr << "train: " << preset << (merged ? " merged" : "") << " seed " << so.seed
                    << ": the pipeline's room failed; the generator's room is used\n";
          room = room_from_truth(truth);
        }
        OcclusionResult occ = label_occlusion(all, room, origins, jo.occlusion);
        int np = 0, nn = 0;
        std::vector<std::array<float, kOpeningFeatures>> scene_neg, scene_pos;
        for (const auto& s : occ.surfaces) {
          if (s.kind != "wall") continue;
          const auto& g = s.grid;
          const double c = g.cell;
          auto rel = [&](const json& p, int axis) {
            const std::array<double, 3>& ax = axis == 0 ? g.u : g.v;
            double r = 0;
            for (int i = 0; i < 3; ++i) r += (p[i].get<double>() - g.origin[i]) * ax[i];
            return r / c;
          };
          // The truth wall whose plane holds this wall's centre.
          std::array<double, 3> ctr{};
          for (int i = 0; i < 3; ++i) ctr[i] = g.origin[i] + g.u[i] * g.width * c / 2 + g.v[i] * g.height * c / 2;
          std::vector<CellRect> rects;
          for (const auto& tw : truth["rooms"][0]["walls"]) {
            const auto n = tw["plane"]["normal"];
            const double dist = n[0].get<double>() * ctr[0] + n[1].get<double>() * ctr[1] + n[2].get<double>() * ctr[2] + tw["plane"]["d"].get<double>();
            double un = 0;
            for (int i = 0; i < 3; ++i) un += n[i].get<double>() * g.u[i];
            if (std::fabs(dist) > 0.2 || std::fabs(un) > 0.2) continue;
            for (const auto& o : tw["openings"]) {
              CellRect r{1e9, -1e9, 1e9, -1e9};
              for (const auto& p : o["corners"]) {
                r.x0 = std::min(r.x0, rel(p, 0)), r.x1 = std::max(r.x1, rel(p, 0));
                r.y0 = std::min(r.y0, rel(p, 1)), r.y1 = std::max(r.y1, rel(p, 1));
              }
              rects.push_back(r);
            }
          }
          for (const auto& cd : wall_candidates(s, jo.openings)) {
            double best = 0;
            for (auto& r : rects) best = std::max(best, iou(r, cd));
            if (best >= 0.5) scene_pos.push_back(cd.f), ++np;
            else if (best < 0.3) scene_neg.push_back(cd.f), ++nn;  // in between: ambiguous, left out
          }
        }
        // Negatives are kept per scene (at most 4 per positive of that scene, at least 50):
        // one large hall's 60,000 would otherwise crowd out every small room's clutter.
        std::shuffle(scene_pos.begin(), scene_pos.end(), rng);
        scene_pos.resize(std::min(scene_pos.size(), static_cast<std::size_t>(a->max_positives)));
        pos.insert(pos.end(), scene_pos.begin(), scene_pos.end());
        std::shuffle(scene_neg.begin(), scene_neg.end(), rng);
        scene_neg.resize(std::min(scene_neg.size(), std::max<std::size_t>(50, 4 * scene_pos.size())));
        neg.insert(neg.end(), scene_neg.begin(), scene_neg.end());
        ++used;
        std::cerr << "train: " << preset << (merged ? " merged" : "") << " seed " << so.seed << ": " << np << " positive, " << nn
                  << " negative candidates\n";
        fs::remove_all(dir);
      }
    fs::remove_all(tmp);
    // Negatives outnumber positives by far: keep at most 4 per positive, drawn with the seed.
    std::shuffle(neg.begin(), neg.end(), rng);
    if (neg.size() > 4 * pos.size()) neg.resize(4 * pos.size());
    std::vector<std::array<float, kOpeningFeatures>> x = pos;
    std::vector<int> y(pos.size(), 1);
    for (auto& f : neg) x.push_back(f), y.push_back(-1);
    const TrainReport r = train_opening_svm(x, y, a->seed, a->out);
    std::cout << json{{"model", a->out}, {"scenes", used}, {"samples", r.samples}, {"positives", r.positives}, {"C", r.c}, {"gamma", r.gamma},
                      {"training_accuracy", r.cv_accuracy}}.dump(1)
              << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
