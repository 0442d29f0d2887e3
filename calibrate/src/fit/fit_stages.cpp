// Stage kinds import.plate_curves and calibrate.multipoint_fit, and `mpdem bench fit`.
#include <cmath>
#include <sstream>

#include "../stages.h"
#include "mpdem/calibrate/fit/csv_import.h"
#include "mpdem/calibrate/fit/multipoint_fit.h"
#include "mpdem/calibrate/fit/synthetic.h"
#include "mpdem/engine/bench_args.h"
#include "mpdem/engine/error.h"

namespace mpdem::calibrate {

namespace {

using engine::InputSpec;
using engine::Json;
using engine::ParamSpec;
using engine::ParamType;

class ImportPlateCurves final : public engine::StageKind {
 public:
  std::string name() const override { return "import.plate_curves"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Plate curves of one loading case from a CSV file (header case,step,plate,distance_m,force_N; one "
           "row per present plate and step; '#' lines are comments) into the curve artifact that "
           "pd.plate_confinement writes. A file may hold several cases: `case` chooses one.";
  }
  std::vector<ParamSpec> params() const override {
    ParamSpec file{"file", ParamType::kFile, nullptr, "", {}, {}, false, false, {}, false, true,
                   "CSV file; its content hash, not its path, enters the task key"};
    ParamSpec which{"case", ParamType::kString, nullptr, "", {}, {}, false, false, {}, true, false,
                    "case to import; null: the file must hold exactly one"};
    ParamSpec radius{"radius_m", ParamType::kNumber, nullptr, "m", 0.0, {}, true, false, {}, false, true,
                     "grain radius R (first contact at distance_m = R)"};
    ParamSpec youngs{"youngs_modulus_Pa", ParamType::kNumber, nullptr, "Pa", 0.0, {}, true, false, {}, false, true,
                     "Young's modulus of the grain material"};
    ParamSpec poisson{"poisson_ratio", ParamType::kNumber, nullptr, "1", -1.0, 0.5, true, true, {}, false, true,
                      "Poisson ratio of the grain material"};
    return {file, which, radius, youngs, poisson};
  }
  std::vector<InputSpec> inputs() const override { return {}; }

  Json Run(engine::StageContext& ctx) const override {
    const Json& p = ctx.params;
    std::optional<std::string> which;
    if (p.contains("case") && !p.at("case").is_null()) which = p.at("case").get<std::string>();
    const fit::CsvImport imported =
        fit::ImportPlateCurvesCsv(p.at("file").get<std::string>(), which, p.at("radius_m").get<double>(),
                                  p.at("youngs_modulus_Pa").get<double>(), p.at("poisson_ratio").get<double>());
    const PlateCurves& c = imported.curves;
    c.Write(ctx.artifact);
    std::vector<std::int64_t> step_number(imported.step_number.begin(), imported.step_number.end());
    ctx.artifact.WriteInts("step_number", step_number);
    double max_strain = 0.0, max_force = 0.0;
    Json present = Json::array();
    for (int a = 0; a < kPlates; ++a) {
      if (!c.present[a]) continue;
      present.push_back(a);
      for (int s = 0; s < c.steps(); ++s) {
        max_strain = std::max(max_strain, c.strain(s, a));
        max_force = std::max(max_force, c.force(s, a));
      }
    }
    ctx.log.Info("imported case " + c.case_name + ": " + std::to_string(c.steps()) + " steps, " +
                 std::to_string(present.size()) + " plates");
    return {{"case", c.case_name},       {"source", "import"},        {"steps", c.steps()},
            {"rows", imported.rows},     {"plates_present", present}, {"max_strain", max_strain},
            {"max_force_N", max_force}, {"cases_in_file", imported.cases_in_file}};
  }
};

Json DefaultInitial() {
  const fit::FitOptions o;
  Json j = Json::object();
  for (int i = 0; i < fit::kNumParameters; ++i) j[fit::kParameterNames[i]] = o.initial[i];
  return j;
}

Json DefaultBounds() {
  const fit::FitOptions o;
  Json j = Json::object();
  for (int i = 0; i < fit::kNumParameters; ++i) j[fit::kParameterNames[i]] = {o.lower[i], o.upper[i]};
  return j;
}

class MultipointFit final : public engine::StageKind {
 public:
  std::string name() const override { return "calibrate.multipoint_fit"; }
  int version() const override { return 1; }
  std::string doc() const override {
    return "Fits the multipoint law (DESIGN.md section 4) to plate curves: closed-form start from log-log "
           "slopes, NLopt bounded global search, Ceres Levenberg-Marquardt with autodiff, covariance scaled by "
           "sigma^2 = 2 cost/(n-p). Symmetric plates (equal distance histories) are averaged into one "
           "observation. Reports estimates, standard errors, 95% intervals, correlations, identifiability.";
  }
  std::vector<ParamSpec> params() const override {
    const fit::FitOptions d;
    auto spec = [](std::string name, ParamType type, Json def, std::string unit, std::string doc) {
      ParamSpec s;
      s.name = std::move(name), s.type = type, s.default_value = std::move(def), s.unit = std::move(unit);
      s.doc = std::move(doc);
      return s;
    };
    std::vector<ParamSpec> out;
    auto law = spec("law", ParamType::kString, "seed", "", "force variant: seed (the talk's) or variational (dE/du)");
    law.choices = {"seed", "variational"};
    out.push_back(law);
    out.push_back(spec("free", ParamType::kArray, Json::array({"A", "p", "m", "beta"}), "",
                       "free parameters, a subset of A, p, m, beta, hertz_scale; the rest stay at `initial`"));
    out.push_back(spec("initial", ParamType::kObject, DefaultInitial(), "",
                       "start/fixed value per parameter {NAME: value}; missing names keep the default"));
    out.push_back(spec("bounds", ParamType::kObject, DefaultBounds(), "",
                       "bounds per parameter {NAME: [lower, upper]}; missing names keep the default"));
    out.push_back(spec("strain_window", ParamType::kArray, Json::array({d.strain_min, d.strain_max}), "1",
                       "[min, max] loading strain (largest plate strain) of the steps used"));
    out.push_back(spec("case_weights", ParamType::kObject, Json::object(), "1",
                       "weight per case name {CASE: w}, default 1; 0 leaves a case out"));
    auto loss = spec("loss", ParamType::kString, "none", "", "robust loss on each observation");
    loss.choices = {"none", "huber", "soft_l1", "cauchy"};
    out.push_back(loss);
    auto loss_scale = spec("loss_scale_N", ParamType::kNumber, d.loss_scale_N, "N", "misfit where the robust loss bends");
    loss_scale.minimum = 0.0, loss_scale.exclusive_minimum = true;
    out.push_back(loss_scale);
    auto global = spec("global", ParamType::kString, "direct_l", "", "bounded global search before Levenberg-Marquardt");
    global.choices = {"direct_l", "crs2", "none"};
    out.push_back(global);
    auto evals = spec("global_evals", ParamType::kInteger, d.global_evals, "", "cost evaluations of the global search");
    evals.minimum = 1;
    out.push_back(evals);
    out.push_back(spec("hertz", ParamType::kBool, d.hertz, "", "include the Hertz pair term H (4/3) E/(1-nu^2) R^2 eps^1.5"));
    auto weighting = spec("weighting", ParamType::kString, "relative", "",
                          "relative: residual (F_model - F_data)/max(|F_data|, floor); absolute: in newtons");
    weighting.choices = {"relative", "absolute"};
    out.push_back(weighting);
    auto groups = spec("plate_groups", ParamType::kString, "average", "",
                       "equivalent plates (same distance history): average = one observation of weight 1 (errors "
                       "shared, as in PD), count = weight M (independent errors)");
    groups.choices = {"average", "count"};
    out.push_back(groups);
    auto floor = spec("relative_floor", ParamType::kNumber, d.relative_floor, "1",
                      "floor of the relative scale as a fraction of the case's largest force");
    floor.minimum = 0.0, floor.exclusive_minimum = true, floor.maximum = 1.0;
    out.push_back(floor);
    auto iterations = spec("max_iterations", ParamType::kInteger, d.max_iterations, "", "Levenberg-Marquardt iterations");
    iterations.minimum = 1;
    out.push_back(iterations);
    auto seed = spec("seed", ParamType::kInteger, static_cast<std::int64_t>(d.seed), "", "random seed of crs2");
    seed.minimum = 0;
    out.push_back(seed);
    return out;
  }
  std::vector<InputSpec> inputs() const override {
    InputSpec curves;
    curves.role = "curves";
    curves.required = true;
    curves.many = true;
    curves.kinds = {"pd.plate_confinement", "import.plate_curves"};
    curves.doc = "plate curves of any number of loading cases";
    return {curves};
  }
  std::optional<std::string> Check(const Json& params) const override {
    try {
      return fit::FitOptions::FromParams(params).Validate();
    } catch (const UserError& e) {
      return std::string(e.what());
    }
  }
  Json Run(engine::StageContext& ctx) const override {
    const fit::FitOptions options = fit::FitOptions::FromParams(ctx.params);
    std::vector<PlateCurves> curves;
    auto it = ctx.inputs.find("curves");
    if (it != ctx.inputs.end())
      for (const engine::InputArtifact& input : it->second) curves.push_back(PlateCurves::Read(input.Open()));
    const fit::FitResult result = fit::FitMultipointLaw(curves, options);
    result.Write(ctx.artifact);
    ctx.log.Info(result.BriefReport());
    for (const std::string& w : result.warnings) ctx.log.Warn(w);
    return result.SummaryJson();
  }
};

// `mpdem bench fit [--residuals N] [--global direct_l|crs2|none] [--json]`: the whole fit
// (start, global search, LM, covariance) of A, p, m, beta to synthetic curves of four cases
// with 1% noise.
int BenchFit(const std::vector<std::string>& args, std::ostream& out) {
  int residuals = 10000;
  bool json = false;
  std::string global = "direct_l";
  fit::FitOptions options;
  CLI::App app{"the whole fit (start, global search, LM, covariance) of A, p, m, beta to synthetic "
               "curves of four loading cases with 1% noise",
               "mpdem bench fit"};
  app.add_option("--residuals", residuals, "residuals in the fit (about 6 per load step)")
      ->check(CLI::Range(60, 10000000));
  app.add_option("--global", global, "global search before LM")
      ->check(CLI::IsMember({"direct_l", "crs2", "none"}));
  app.add_flag("--json", json, "print one JSON object");
  if (const auto status = engine::ParseBenchArgs(app, args, out)) return *status;
  options.global = *fit::GlobalSearchFromString(global);
  // uniaxial and triaxial give 1 observation per step, ratio:0 and ratio:0.5 give 2.
  const std::vector<std::string> cases = {"uniaxial", "triaxial", "ratio:0", "ratio:0.5"};
  fit::SyntheticSpec spec;
  spec.steps = residuals / 6 - 1;
  spec.relative_noise = 0.01;
  std::vector<PlateCurves> curves;
  for (const auto& c : cases) curves.push_back(fit::MakeSyntheticCurves(c, spec));
  fit::FitResult result;
  const double ns = engine::MeasureNanosecondsPerCall(
      "fit", [&] { result = fit::FitMultipointLaw(curves, options); }, 0.5);
  const double seconds = ns * 1e-9;
  if (json) {
    Json j = {{"bench", "fit"},
              {"residuals", result.residuals},
              {"free_parameters", result.free_index.size()},
              {"global", fit::ToString(options.global)},
              {"global_evaluations", result.global_evaluations},
              {"lm_iterations", result.iterations},
              {"seconds_per_fit", seconds},
              {"target_seconds", 1.0},
              {"identifiable", result.identifiable},
              {"r2", result.r2},
              {"peak_rss_bytes", engine::PeakRssBytes()}};
    out << j.dump(2) << "\n";
  } else {
    out << "bench fit: " << result.residuals << " residuals, " << result.free_index.size() << " free parameters, "
        << seconds << " s per fit (target < 1 s; global " << fit::ToString(options.global) << ", "
        << result.global_evaluations << " evaluations, " << result.iterations << " LM iterations)\n"
        << result.BriefReport();
  }
  return 0;
}

}  // namespace

void RegisterFitStages(engine::Registry& registry, engine::BenchRegistry& benches) {
  registry.Register(std::make_unique<ImportPlateCurves>());
  registry.Register(std::make_unique<MultipointFit>());
  benches.Register({"fit", "multipoint fit of 4 parameters to 10 000 residuals incl. covariance (--residuals N, --json)",
                    BenchFit});
}

}  // namespace mpdem::calibrate
