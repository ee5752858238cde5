#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "pipeline/eval/eval.hpp"

namespace roomtrace::cli {

Run add_eval(CLI::App& app) {
  struct Args {
    std::string truth, model, reconstructed;
    EvalOptions opt;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("eval", "Score a model.json against a generated scene's truth.json; prints a JSON report");
  sub->add_option("--truth", a->truth, "truth.json written by roomtrace synth")->required();
  sub->add_option("--model", a->model, "model.json written by roomtrace reconstruct")->required();
  sub->add_option("--reconstructed", a->reconstructed, "reconstructed.ply: RMS of the reconstructed points to the true surfaces");
  sub->add_option("--buffer", a->opt.buffer, "ISPRS buffer in metres")->capture_default_str();
  sub->add_option("--iou", a->opt.opening_iou, "IoU at which an opening matches")->capture_default_str();
  return [a]() {
    nlohmann::json r = run_eval(a->truth, a->model, a->reconstructed, a->opt);
    std::cout << r.dump(2) << "\n";
    std::cerr << "eval: " << r["summary"].get<std::string>() << "\n";
    return 0;
  };
}

}  // namespace roomtrace::cli
