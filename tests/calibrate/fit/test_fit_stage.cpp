// The two stage kinds through StageKind::Run, as the engine calls them: import.plate_curves
// on the example CSV, then calibrate.multipoint_fit on the published import artifacts.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "artifact_store.h"  // engine-internal PublishArtifact: the fit reads HDF5 inputs
#include "mpdem/calibrate/plate_curves.h"
#include "mpdem/calibrate/register.h"
#include "mpdem/engine/error.h"

namespace mpdem::calibrate {
namespace {

namespace fs = std::filesystem;
using engine::Json;

const std::string kExample = std::string(MPDEM_SOURCE_DIR) + "/data/examples/plate_curves_example.csv";

struct Stages {
  engine::Registry registry;
  engine::BenchRegistry benches;
  Stages() { RegisterCalibrateStages(registry, benches); }
  const engine::StageKind& Kind(const std::string& name) const {
    const engine::StageKind* k = registry.Find(name);
    MPDEM_ASSERT(k != nullptr, "stage kind " + name + " is not registered");
    return *k;
  }
};

// Params with the defaults of the kind filled in, then `given` on top (what the engine does).
Json Resolve(const engine::StageKind& kind, const Json& given) {
  Json params = Json::object();
  for (const auto& spec : kind.params()) params[spec.name] = spec.default_value;
  for (const auto& [k, v] : given.items()) params[k] = v;
  return params;
}

struct RunResult {
  engine::ArtifactWriter artifact;
  Json summary;
  std::vector<std::string> warnings;
};

RunResult RunStage(const engine::StageKind& kind, const Json& params,
              const std::map<std::string, std::vector<engine::InputArtifact>>& inputs = {}) {
  RunResult out;
  const engine::Logger log([&](const std::string& level, const std::string& message) {
    if (level == "warning") out.warnings.push_back(message);
  });
  engine::StageContext ctx{params, inputs, 1, "test-key", "test", log, out.artifact};
  out.summary = kind.Run(ctx);
  return out;
}

Json ImportParams(const std::string& which) {
  return {{"file", kExample}, {"case", which}, {"radius_m", 5e-4}, {"youngs_modulus_Pa", 5e9}, {"poisson_ratio", 0.4}};
}

TEST(FitStages, AreRegisteredWithTheirParameters) {
  Stages s;
  const auto& fit = s.Kind("calibrate.multipoint_fit");
  std::vector<std::string> names;
  for (const auto& p : fit.params()) names.push_back(p.name);
  for (const char* required : {"law", "free", "initial", "bounds", "strain_window", "case_weights", "loss",
                               "loss_scale_N", "global", "global_evals", "hertz"})
    EXPECT_NE(std::find(names.begin(), names.end(), required), names.end()) << required;
  ASSERT_EQ(fit.inputs().size(), 1u);
  EXPECT_EQ(fit.inputs()[0].role, "curves");
  EXPECT_TRUE(fit.inputs()[0].many);
  EXPECT_NE(s.benches.Find("fit"), nullptr);
  const auto& import = s.Kind("import.plate_curves");
  EXPECT_EQ(import.params()[0].type, engine::ParamType::kFile);
}

TEST(FitStages, CheckNamesTheParameter) {
  Stages s;
  const auto& fit = s.Kind("calibrate.multipoint_fit");
  EXPECT_FALSE(fit.Check(Resolve(fit, Json::object())).has_value());
  EXPECT_EQ(*fit.Check(Resolve(fit, {{"free", {"A", "hertz_scale"}}, {"hertz", false}})),
            "free: hertz_scale is free but hertz is false");
  EXPECT_EQ(fit.Check(Resolve(fit, {{"bounds", {{"beta", {0.5, 0.1}}}}}))->rfind("bounds.beta:", 0), 0u);
  EXPECT_EQ(fit.Check(Resolve(fit, {{"initial", {{"Q", 1.0}}}}))->rfind("initial.Q: unknown parameter", 0), 0u);
}

TEST(FitStages, ImportWritesTheCurveSchema) {
  Stages s;
  const RunResult r = RunStage(s.Kind("import.plate_curves"), ImportParams("ratio:0.5"));
  EXPECT_EQ(r.summary["case"], "ratio:0.5");
  EXPECT_EQ(r.summary["steps"], 31);
  EXPECT_EQ(r.summary["rows"], 31 * 12);
  EXPECT_EQ(r.summary["cases_in_file"].size(), 4u);
  const auto& d = r.artifact.datasets();
  for (const char* name : {"plate_distance_m", "plate_force_N", "plate_present", "step_valid", "plate_rate", "step_number"})
    EXPECT_TRUE(d.count(name)) << name;
  EXPECT_EQ(d.at("plate_force_N").dims, (std::vector<std::size_t>{31, 12}));
  EXPECT_EQ(std::get<std::string>(r.artifact.root_attributes().at("source")), "import");
  try {
    RunStage(s.Kind("import.plate_curves"), Resolve(s.Kind("import.plate_curves"), ImportParams("nonsense")));
    ADD_FAILURE() << "expected a UserError";
  } catch (const UserError& e) {
    EXPECT_NE(std::string(e.what()).find("case: 'nonsense' is not in"), std::string::npos) << e.what();
  }
}

TEST(FitStages, FitOfImportedExampleRecoversItsParameters) {
  Stages s;
  const fs::path cache = fs::temp_directory_path() / ("mpdem_fit_stage_test_" + std::to_string(::getpid()));
  fs::remove_all(cache);
  std::map<std::string, std::vector<engine::InputArtifact>> inputs;
  for (const char* which : {"uniaxial", "triaxial", "ratio:0", "ratio:0.5"}) {
    const RunResult imported = RunStage(s.Kind("import.plate_curves"), ImportParams(which));
    const std::string key = std::string(64 - std::string(which).size(), '0') + which;
    engine::InputArtifact in;
    in.key = key;
    in.stage = "curves";
    in.kind = "import.plate_curves";
    in.summary = imported.summary;
    in.file = engine::PublishArtifact(imported.artifact, imported.summary, Json::object(), cache, key).file;
    inputs["curves"].push_back(in);
  }
  const auto& fit = s.Kind("calibrate.multipoint_fit");
  const RunResult r = RunStage(fit, Resolve(fit, Json::object()), inputs);
  const Json& p = r.summary["parameters"];
  // The example was generated with A = 0.056, p = 0.17, m = 1.33, beta = 0.011 (README).
  const std::map<std::string, double> truth = {{"A", 0.056}, {"p", 0.17}, {"m", 1.33}, {"beta", 0.011}};
  for (const auto& [name, value] : truth) {
    const auto ci = p[name]["ci95"];
    EXPECT_LE(ci[0].get<double>(), value) << name << " " << p[name].dump();
    EXPECT_GE(ci[1].get<double>(), value) << name << " " << p[name].dump();
  }
  EXPECT_TRUE(r.summary["identifiable"].get<bool>());
  for (const auto& [name, c] : r.summary["cases"].items()) EXPECT_GT(c["r2"].get<double>(), 0.99) << name;
  const auto& d = r.artifact.datasets();
  for (const char* name : {"parameters/value", "parameters/se", "covariance", "correlation", "singular_values",
                           "cases/ratio:0/force_model_N", "cases/ratio:0/force_data_N", "cases/ratio:0/residual_N",
                           "cases/ratio:0/strain", "cases/triaxial/loading_strain"})
    EXPECT_TRUE(d.count(name)) << name;
  EXPECT_EQ(d.at("cases/ratio:0/force_model_N").dims, (std::vector<std::size_t>{31, 2}));
  fs::remove_all(cache);
}

TEST(FitStages, BenchFitRunsAndReportsJson) {
  Stages s;
  std::ostringstream out;
  EXPECT_EQ(s.benches.Find("fit")->run({"--residuals", "600", "--json"}, out), 0);
  const Json j = Json::parse(out.str());
  EXPECT_EQ(j["bench"], "fit");
  EXPECT_GE(j["residuals"].get<int>(), 600);
  EXPECT_EQ(j["free_parameters"], 4);
  EXPECT_GT(j["seconds_per_fit"].get<double>(), 0.0);
  std::ostringstream bad;
  EXPECT_EQ(s.benches.Find("fit")->run({"--frobnicate"}, bad), 2);
}

}  // namespace
}  // namespace mpdem::calibrate
