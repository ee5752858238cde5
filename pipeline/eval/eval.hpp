#pragma once
// `roomtrace eval`: scores a model.json against a generated scene's truth.json.
#include <nlohmann/json.hpp>
#include <string>

namespace roomtrace {

struct EvalOptions {
  double match_angle_deg = 10;   // deg, a model surface matches a truth surface of its kind within this angle...
  double match_offset = 0.30;    // m, ...and this distance of the truth centroid to the model plane
  double buffer = 0.10;          // m, ISPRS completeness/correctness buffer
  double sample = 0.05;          // m, spacing of the points sampled on surfaces for the ISPRS metrics
  double opening_iou = 0.5;      // an opening matches at this IoU in the wall plane
  void check() const;
};

// Loads and validates both files (errors name the file and field), then returns the report:
// surfaces, ISPRS wall metrics, openings, occlusion labels (when the model has label images)
// and reconstructed-point accuracy (when reconstructed_ply is not empty).
nlohmann::json run_eval(const std::string& truth_path, const std::string& model_path,
                        const std::string& reconstructed_ply = "", const EvalOptions& opt = {});

// The model a perfect pipeline would write for this truth (used to test the judge).
nlohmann::json model_from_truth(const nlohmann::json& truth);

}  // namespace roomtrace
