// xcv-export: trajectory model + identified dynamics (+ machine config) -> the model file the
// machine loads, and optionally the same model as a constexpr C++ header.
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "xcv/dmp.h"
#include "xcv/offline/export.h"
#include "xcv/offline/tool_checks.h"
#include "xcv/types.h"

#include "command_line.h"

int main(int argc, char** argv) {
  xcv::offline::RemoveTemporaryFilesOnSignal();
  CLI::App app{
      "xcv-export: combine a trajectory model (xcv-model file from xcv-train or xcv-model build)\n"
      "and identified dynamics (xcv-dynamics file from xcv-identify) into one model file\n"
      "(xcv-model v" +
      std::to_string(xcv::kModelVersion) +
      ") and, with --header, a C++ header with the same content as constexpr data\n"
      "(load it with xcv::ModelFromData, xcv/model_data.h). Both are self-checked before\n"
      "anything is written; outputs are replaced atomically, and a failed run writes nothing."};
  app.set_version_flag("--version", std::string("xcv-export ") + XCV_VERSION);
  xcv::offline::ExportOptions o;
  app.add_option("--trajectory", o.trajectory_path, "trajectory model (xcv-model file)")
      ->required();
  app.add_option("--dynamics", o.dynamics_path, "dynamics parameters (xcv-dynamics JSON)")
      ->required();
  app.add_option("--machine", o.machine_path,
                 "machine config that must equal the trajectory model's (e.g. "
                 "data/machine_dx380lc.json); checked when given");
  app.add_option("-o,--out", o.output_path, "model file to write, e.g. models/<name>.json")
      ->required()
      ->check(xcv::tools::kOutputPath);
  CLI::Option* header =
      app.add_option("--header", o.header_path, "C++ header to write, e.g. models/<name>.h");
  app.add_option("--namespace", o.header_namespace, "C++ namespace of the header's data")
      ->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& ns) -> std::string {
            return xcv::offline::IsNamespace(ns)
                       ? std::string()
                       : "\"" + ns +
                             "\" is not a C++ namespace (identifiers separated by ::, "
                             "none a C++ keyword)";
          },
          "NAMESPACE"))
      ->needs(header);  // it was ignored without a word
  app.add_option("--observer-discretisation", o.observer_discretisation,
                 "observer discretisation: tustin or period_mean (default: the trajectory "
                 "model's: tustin from xcv-model build and xcv-train, xcv-train --forces the force "
                 "traces' observer)")
      ->check(CLI::IsMember({"tustin", "period_mean"}));
  app.add_option("--observer-bandwidth", o.observer_bandwidth,
                 "observer bandwidth K0 / 2 pi [Hz] for every joint (default 0: the trajectory "
                 "model's gains: 3 Hz from xcv-model build and xcv-train, xcv-train --forces the "
                 "force traces'); tustin allows at most "
                 "1 / (2 pi max_dt)")
      ->check(xcv::tools::ObserverBandwidth(true));
  app.add_option("--created", o.created,
                 "provenance time stamp (ISO 8601 UTC; default: now): the same inputs then "
                 "give byte-identical files")
      ->check(xcv::tools::kUtcTimestamp);
  app.add_option("--tau", o.tau,
                 "duration of the dig [s] (0: the trajectory model's, the experts' pace): the "
                 "same path slower, e.g. 12 for a machine with more delay than the simulator's "
                 "(docs/evaluation.md, \"A slower dig\")")
      ->capture_default_str()
      // 0 (the model's) or at least DmpParams::kMinTau; the most depends on the model's dt and
      // is checked once the model is read.
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            double v = 0.0;
            if (std::string why = xcv::tools::ReadFinite(text, &v); !why.empty()) return why;
            if (v == 0.0 || v >= xcv::DmpParams::kMinTau) return std::string();
            return text + " is not 0 (the model's) or >= 1 s";
          },
          "0 or >= 1"));
  if (const int rc = xcv::tools::ParseCommandLine(app, argc, argv); rc >= 0) return rc;

  xcv::Model model;
  std::vector<std::string> notes;
  const xcv::Status st = xcv::offline::ExportModel(o, &model, &notes);
  if (!st.ok()) {
    std::fprintf(stderr, "xcv-export: error: %s\n", st.ToString().c_str());
    return 1;
  }
  for (const std::string& note : notes) std::printf("xcv-export: note: %s\n", note.c_str());
  std::printf("xcv-export: wrote %s (xcv-model %d, payload sha256 %s)\n", o.output_path.c_str(),
              xcv::kModelVersion, xcv::ModelPayloadDigest(model).c_str());
  if (!o.header_path.empty()) {
    std::printf("xcv-export: wrote %s (namespace %s, xcv::ModelFromData(%s::kModelData, ...))\n",
                o.header_path.c_str(), o.header_namespace.c_str(), o.header_namespace.c_str());
  }
  std::printf("  machine      %s\n", model.machine.name.c_str());
  std::printf("  dynamics     %s (%s)\n", model.dynamics.provenance.method.c_str(),
              o.dynamics_path.c_str());
  std::printf("  observer     %s, bandwidth %.4g / %.4g / %.4g Hz\n",
              xcv::ObserverDiscretisationName(model.observer.discretisation),
              model.observer.gain(0) / (2.0 * xcv::kPi),
              model.observer.gain(1) / (2.0 * xcv::kPi),
              model.observer.gain(2) / (2.0 * xcv::kPi));
  std::printf("  dig          tau %.3g s (%d steps)\n", model.trajectory.dmp.tau,
              model.trajectory.dmp.NominalSteps());
  std::printf("  threshold    F_th = max(%.4g, %.4g + %.4g slope + %.4g depth) N\n",
              model.trajectory.force_threshold.min,
              model.trajectory.force_threshold.coefficients(0),
              model.trajectory.force_threshold.coefficients(1),
              model.trajectory.force_threshold.coefficients(2));
  std::printf(
      "  test vectors %zu MLP, %zu rollout points, %zu force threshold, %zu observer: "
      "verified\n",
      model.mlp_vectors.size(), model.rollout_vector.positions.size(),
      model.force_threshold_vectors.size(), model.observer_vector.size());
  return 0;
}
