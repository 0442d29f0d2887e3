// validate.die_compaction, validate.compare and `mpdem bench dem` (docs/design.md §6).
#include "mpdem/validate/dem_stages.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

#include "mpdem/engine/bench.h"
#include "mpdem/engine/bench_args.h"
#include "mpdem/engine/param_table.h"
#include "mpdem/engine/error.h"
#include "mpdem/engine/random.h"
#include "mpdem/validate/compaction.h"
#include "mpdem/validate/compare.h"
#include "mpdem/validate/packing.h"
#include "vector_pow.h"
#include "stages.h"

namespace mpdem::validate {
namespace {

using engine::InputSpec;
using engine::Json;
using engine::ParamSpec;
using engine::ParamType;
constexpr double kPi = 3.14159265358979323846;

Json DefaultLawObject() {
  return Json{{"variant", "seed"}, {"A", 0.056}, {"p", 0.17}, {"m", 1.33}, {"beta", 0.011}, {"hertz_scale", 1.0}};
}

// The ranges the kernel needs, for a law from either source; "NAME: why" or nothing.
std::optional<std::string> CheckLawRanges(const dem::LawSetup& law) {
  const auto& lp = law.parameters;
  if (!(lp.A > 0)) return "A: must be > 0";
  if (!(lp.p > 0)) return "p: must be > 0";
  if (!(lp.m >= 0)) return "m: must be >= 0";
  if (!(lp.beta >= 0)) return "beta: must be >= 0";
  if (!(lp.hertz_scale >= 0)) return "hertz_scale: must be >= 0";
  if (!(lp.threshold >= 0)) return "threshold: must be >= 0";
  if (lp.threshold > 0 && !(lp.m >= 1))
    return "m: must be >= 1 with a threshold ((tau - tau_0)^m with m < 1 has an unbounded slope at "
           "tau_0, which the time step cannot bound)";
  if (law.variant != law::Variant::kPlastic) return std::nullopt;
  if (!(lp.hertz_scale > 0)) return "hertz_scale: must be > 0 for the plastic law";
  if (!(lp.pair_beta >= 0)) return "pair_beta: must be >= 0";
  if (!(lp.yield_ratio > 0)) return "yield_ratio: must be > 0";
  if (!(lp.recovery >= -1 && lp.recovery <= 1)) return "recovery: must lie in [-1, 1]";
  if (!(lp.unloading_exponent > 0)) return "unloading_exponent: must be > 0";
  if (!(lp.onset_smoothing >= 0)) return "onset_smoothing: must be >= 0";
  if (!(lp.pair_softening >= 0)) return "pair_softening: must be >= 0";
  return std::nullopt;
}

// law_parameters {variant, NAME: value, ...} (names: law::kParameterNames): seed and
// variational need A, p, m, beta; plastic also its pair term's yield_ratio, recovery and
// unloading_exponent (its unloading is the law's, not a default); onset_smoothing and
// pair_softening default to law::Parameters' values (the fit's initial ones).
std::optional<std::string> ReadLawObject(const Json& object, dem::LawSetup& law) {
  if (!object.is_object()) return "law_parameters: must be an object";
  law = dem::LawSetup{};
  law.parameters = law::Parameters<double>{0, 0, 0, 0, 1.0};
  const auto fields = law::ParameterFields(law.parameters);
  std::string names;
  for (const char* name : law::kParameterNames) names += std::string(", ") + name;
  for (auto it = object.begin(); it != object.end(); ++it) {
    const std::string& k = it.key();
    if (k == "variant") {
      const auto variant = it->is_string() ? law::VariantFromString(it->get<std::string>()) : std::nullopt;
      if (!variant) return "law_parameters.variant: must be \"seed\", \"variational\" or \"plastic\"";
      law.variant = *variant;
      continue;
    }
    const auto* name = std::find_if(law::kParameterNames.begin(), law::kParameterNames.end(),
                                    [&](const char* n) { return k == n; });
    if (name == law::kParameterNames.end())
      return "law_parameters." + k + ": unknown key (expected variant" + names + ")";
    if (!it->is_number()) return "law_parameters." + k + ": must be a number";
    *fields[name - law::kParameterNames.begin()] = it->get<double>();
  }
  std::vector<const char*> required = {"A", "p", "m", "beta"};
  if (law.variant == law::Variant::kPlastic)
    required.insert(required.end(), {"yield_ratio", "recovery", "unloading_exponent"});
  for (const char* k : required)
    if (!object.contains(k))
      return std::string("law_parameters.") + k + ": missing" +
             (law.variant == law::Variant::kPlastic ? " (the plastic law needs it)" : "");
  if (auto m = CheckLawRanges(law)) return "law_parameters." + *m;
  return std::nullopt;
}

std::optional<std::string> CheckLawObject(const Json& object) {
  dem::LawSetup law;
  return ReadLawObject(object, law);
}

// validate.die_compaction's parameters: the kernel's (dem::Options) and the protocol's
// (dem::CompactionOptions), whose member initialisers are the defaults; the packing is an input.
struct DieCompactionParams {
  dem::CompactionOptions compaction;
  dem::Options dem;
  // S of the contact memory; null: dem::Options' default for seed and variational. The plastic
  // law unloads along its fitted pair term and takes none.
  std::optional<double> unloading_stiffness_ratio;
  Json law_parameters = DefaultLawObject();
};

const engine::ParamTable<DieCompactionParams>& DieCompactionTable() {
  using O = DieCompactionParams;
  using C = dem::CompactionOptions;
  using D = dem::Options;
  static const auto* table = &(*new engine::ParamTable<O>)
      .Add("max_axial_stress_Pa", &O::compaction, &C::max_axial_stress_Pa,
           {.unit = "Pa", .minimum = 0.0, .exclusive_minimum = true, .doc = "target ram stress"})
      .Add("unload", &O::compaction, &C::unload, {.doc = "unload to zero ram force after the peak"})
      .Add("ram_speed_m_per_s", &O::compaction, &C::ram_speed_m_per_s,
           {.unit = "m/s", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "ram speed (constant), or the cap of the controlled speed"})
      .Add("inertial_number_target", &O::compaction, &C::inertial_number_target,
           {.unit = "1", .minimum = 0.0, .maximum = 0.1,
            .doc = "ram speed controlled to keep this inertial number (0: constant speed)"})
      .Add("min_speed_fraction", &O::compaction, &C::min_speed_fraction,
           {.unit = "1", .minimum = 0.0, .maximum = 1.0, .exclusive_minimum = true,
            .doc = "floor of the controlled ram speed, fraction of ram_speed_m_per_s"})
      .Add("normal_damping_ratio", &O::dem, &D::normal_damping_ratio,
           {.unit = "1", .minimum = 0.0, .maximum = 2.0, .doc = "normal contact damping ratio"})
      .AddEnum("friction", &O::dem, &D::friction, {dem::Friction::kCoulomb, dem::Friction::kDrag}, &dem::ToString,
               {.doc = "coulomb: Cundall-Strack spring with history; drag: -c_t v_t (the talk's)"})
      .Add("friction_grain", &O::dem, &D::friction_grain,
           {.unit = "1", .minimum = 0.0, .doc = "grain-grain Coulomb coefficient"})
      .Add("friction_wall", &O::dem, &D::friction_wall, {.unit = "1", .minimum = 0.0, .doc = "grain-wall Coulomb coefficient"})
      .Add("drag_damping_ratio", &O::dem, &D::drag_damping_ratio,
           {.unit = "1", .minimum = 0.0, .doc = "tangential drag ratio (friction = drag)"})
      .Add("gravity_m_per_s2", &O::dem, &D::gravity_m_per_s2, {.unit = "m/s^2", .minimum = 0.0, .doc = "gravity along -z"})
      .Add("mass_scaling", &O::dem, &D::mass_scaling,
           {.unit = "1", .minimum = 1.0, .doc = "inertia multiplier (quasi-static)"})
      .Add("unloading_stiffness_ratio", &O::unloading_stiffness_ratio,
           {.unit = "1", .minimum = 1.0,
            .doc = "S: contacts unload along a path S times stiffer (1: no memory); null: " +
                   Json(D{}.unloading_stiffness_ratio).dump() +
                   " for seed and variational; the plastic law unloads along its fitted pair "
                   "term and takes none"})
      .Add("time_step_safety", &O::dem, &D::time_step_safety,
           {.unit = "1", .minimum = 0.0, .maximum = 1.0, .exclusive_minimum = true, .doc = "C in dt = C sqrt(m/K)"})
      .Add("youngs_modulus_Pa", &O::dem, &D::youngs_modulus_Pa,
           {.unit = "Pa", .minimum = 0.0, .exclusive_minimum = true, .doc = "grain Young's modulus"})
      .Add("poisson_ratio", &O::dem, &D::poisson_ratio,
           {.unit = "1", .minimum = -1.0, .maximum = 0.5, .exclusive_minimum = true, .doc = "grain Poisson ratio"})
      .Add("density_kg_per_m3", &O::dem, &D::density_kg_per_m3,
           {.unit = "kg/m^3", .minimum = 0.0, .exclusive_minimum = true, .doc = "grain density"})
      .Add("solid_fraction", &O::compaction, &C::solid_fraction,
           {.unit = "1", .minimum = 0.0, .maximum = 1.0, .exclusive_minimum = true, .doc = "solid fraction of a grain"})
      .Add("output_every", &O::compaction, &C::output_every,
           {.unit = "1", .minimum = 1, .doc = "steps between time-series rows"})
      .Add("snapshots", &O::compaction, &C::snapshots,
           {.unit = "1", .minimum = 0, .doc = "0 none, 1 peak, 2 start+peak, >=3 start, loading..., peak, end"})
      .Add("max_steps", &O::compaction, &C::max_steps,
           {.unit = "1", .minimum = 1, .doc = "fail when the protocol needs more steps"})
      .Add("law_parameters", &O::law_parameters,
           {.doc = "{variant, A, p, m, beta, hertz_scale, threshold; plastic: pair_beta, yield_ratio, "
                   "recovery, unloading_exponent, onset_smoothing, pair_softening}; used when the input `law` "
                   "is absent",
            .type = ParamType::kObject});
  return *table;
}

class DieCompactionStage final : public engine::StageKind {
 public:
  std::string name() const override { return "validate.die_compaction"; }
  // 2: one-pass pair list, SIMD pow (results differ from version 1 in the last bits).
  // 3: torques from the pair's n x F kept in float (results differ from 2 in the last bits).
  // 4: our own SIMD pow instead of libmvec's (the same bits on every CPU; results differ from 3
  //    in the last bits).
  // 5: the small-die warning states the test it made (results otherwise as 4).
  // 6: the plastic law (its pair term with the fitted unloading; no contact memory S, whose
  //    parameter is null by default); S = 1 gives the strain itself exactly (results otherwise
  //    as 5).
  // 7: the packing is the input `packing` (validate.packing) instead of parameters of its own
  //    (results as 6 for the same packing).
  int version() const override { return 7; }
  std::string doc() const override {
    return "DEM die compaction with the multipoint law: the loose packing of input `packing` in its "
           "cylindrical die, ram loading to max_axial_stress_Pa and unloading; time series of stresses "
           "and density, snapshots of grains.";
  }
  std::vector<ParamSpec> params() const override { return DieCompactionTable().Specs(); }
  std::vector<InputSpec> inputs() const override {
    InputSpec law;
    law.role = "law";
    law.required = false;
    law.kinds = {"calibrate.multipoint_fit"};
    law.doc = "fitted law parameters (summary.parameters, summary.law)";
    InputSpec packing;
    packing.role = "packing";
    packing.kinds = {"validate.packing"};
    packing.doc = "the loose packing: grain centres and radii, die radius, column height";
    return {packing, law};
  }
  std::optional<std::string> Check(const Json& params) const override {
    return CheckLawObject(params.at("law_parameters"));
  }
  Json Run(engine::StageContext& ctx) const override;
};

Json DieCompactionStage::Run(engine::StageContext& ctx) const {
  const DieCompactionParams p = DieCompactionTable().Read(ctx.params);
  dem::LawSetup law;
  const engine::InputArtifact* law_input = ctx.Input("law");
  Json law_source;
  if (law_input) {
    law = LawFromFitSummary(law_input->summary, "input `law` (" + law_input->label + ")");
    law_source = law_input->label;
  } else {
    law = LawFromObject(p.law_parameters, "law_parameters");
    law_source = "law_parameters";
  }
  dem::Options options = p.dem;
  if (p.unloading_stiffness_ratio) {
    if (law.variant == law::Variant::kPlastic)
      throw UserError("unloading_stiffness_ratio: the plastic law (" + law_source.get<std::string>() +
                      ") unloads along its fitted pair term and takes no S; leave it null");
    options.unloading_stiffness_ratio = *p.unloading_stiffness_ratio;
  }
  const engine::InputArtifact* packing_input = ctx.Input("packing");
  if (!packing_input) throw TaskError("validate.die_compaction: input `packing` is missing");
  const dem::Packing packing = ReadPacking(*packing_input);
  const int grains = static_cast<int>(packing.radius_m.size());
  const double die_radius = packing.die_radius_m;
  std::vector<std::string> warnings;
  dem::Walls walls;
  walls.cylinder_radius_m = die_radius;
  walls.bottom_z_m = 0.0;
  walls.ram_z_m = packing.height_m;
  dem::System system(options, law, walls, packing.x_m, packing.y_m, packing.z_m, packing.radius_m);
  const dem::CompactionOptions& co = p.compaction;
  ctx.log.Info("die compaction: " + std::to_string(grains) + " grains, die radius " +
               std::to_string(die_radius) + " m, column " + std::to_string(packing.height_m) + " m");
  const auto start = std::chrono::steady_clock::now();
  std::size_t last_logged = 0;
  // Progress for the run's ETA: the stress reached of the target; with unloading, the
  // loading counts for 90% and the fall of the stress for the rest (a short tail). Never
  // reported lower than before (the stress wavers while it falls).
  const double loading_share = co.unload ? 0.9 : 1.0;
  double reported = 0.0;
  const dem::CompactionSeries s = dem::RunCompaction(system, co, ctx.threads, [&](const dem::CompactionSeries& c) {
    const double reached = std::min(1.0, c.max_axial_stress_Pa / co.max_axial_stress_Pa);
    const double fraction =
        c.phase.back() == 0
            ? loading_share * reached
            : loading_share + (1.0 - loading_share) *
                                  std::clamp(1.0 - c.axial_stress_Pa.back() / c.max_axial_stress_Pa, 0.0, 1.0);
    if (fraction > reported) {
      reported = fraction;
      ctx.log.Progress(fraction);
    }
    if (c.time_s.size() >= last_logged + 200) {
      last_logged = c.time_s.size();
      std::ostringstream m;
      m << "step " << system.steps() << " axial " << c.axial_stress_Pa.back() << " Pa, density "
        << c.relative_density.back();
      ctx.log.Info(m.str());
    }
  });
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  auto& a = ctx.artifact;
  a.WriteDoubles("time_s", s.time_s);
  a.WriteDoubles("ram_position_m", s.ram_position_m);
  a.WriteDoubles("axial_stress_Pa", s.axial_stress_Pa);
  a.WriteDoubles("bottom_stress_Pa", s.bottom_stress_Pa);
  a.WriteDoubles("lateral_stress_Pa", s.lateral_stress_Pa);
  a.WriteDoubles("relative_density", s.relative_density);
  a.WriteDoubles("coordination", s.coordination);
  a.WriteDoubles("mean_overlap", s.mean_overlap);
  a.WriteDoubles("max_overlap", s.max_overlap);
  a.WriteDoubles("kinetic_energy_J", s.kinetic_energy_J);
  a.WriteDoubles("inertial_number", s.inertial_number);
  a.WriteDoubles("time_step_s", s.time_step_s);
  a.WriteInts("phase", s.phase);
  a.SetAttribute("phase", "meaning", std::string("0 loading, 1 unloading"));
  a.SetAttribute("inertial_number", "meaning",
                 std::string("NaN while the mean stress is below 1e-3 of max_axial_stress_Pa"));
  a.SetAttribute("kinetic_energy_J", "meaning", std::string("with the scaled masses (mass_scaling)"));
  a.SetAttribute("", "die_radius_m", die_radius);
  a.SetAttribute("", "initial_height_m", packing.height_m);
  a.SetAttribute("", "packing_key", packing_input->key);
  a.SetAttribute("", "mass_scaling", system.options().mass_scaling);
  a.SetAttribute("", "law_variant", law::ToString(law.variant));
  for (std::size_t k = 0; k < s.snapshots.size(); ++k) {
    const dem::Snapshot& snap = s.snapshots[k];
    const std::string g = "snapshots/" + std::to_string(k) + "_" + snap.label + "/";
    const std::size_t n = snap.radius_m.size();
    a.WriteDoubles(g + "position_m", snap.position_m, {n, 3});
    a.WriteDoubles(g + "radius_m", snap.radius_m);
    a.WriteDoubles(g + "theta", snap.theta);
    a.WriteDoubles(g + "tau", snap.tau);
    a.WriteDoubles(g + "force_N", snap.force_N, {n, 3});
    a.SetAttribute(g + "position_m", "time_s", snap.time_s);
    a.SetAttribute(g + "position_m", "axial_stress_Pa", snap.axial_stress_Pa);
    engine::PointSet set;
    set.name = "grains";
    set.positions = g + "position_m";
    set.fields = {g + "radius_m", g + "theta", g + "tau", g + "force_N"};
    set.time = snap.time_s;
    a.DeclarePointSet(set);
  }
  // The law was fitted on PD curves; beyond their strain range it extrapolates.
  double fitted_strain_max = std::numeric_limits<double>::quiet_NaN();
  if (law_input && law_input->summary.contains("strain_range") && law_input->summary["strain_range"].is_array() &&
      law_input->summary["strain_range"].size() == 2)
    fitted_strain_max = law_input->summary["strain_range"][1].get<double>();
  if (!std::isnan(fitted_strain_max) && s.max_contact_strain > fitted_strain_max)
    warnings.push_back("largest contact strain " + std::to_string(s.max_contact_strain) +
                       " exceeds the fitted strain range (max " + std::to_string(fitted_strain_max) + ")");
  else if (std::isnan(fitted_strain_max) && s.max_contact_strain > 0.3)
    warnings.push_back("largest contact strain " + std::to_string(s.max_contact_strain) +
                       " exceeds 0.3, beyond the PD curves the law is usually fitted on");
  if (s.max_inertial_number > 1e-2)
    warnings.push_back("max inertial number " + std::to_string(s.max_inertial_number) +
                       " > 1e-2: not quasi-static; lower ram_speed_m_per_s or mass_scaling");
  if (co.unload && s.final_relative_density < s.fill_relative_density)
    warnings.push_back("relative density after unloading is below the fill density");
  for (const auto& w : warnings) ctx.log.Warn(w);
  Json summary;
  summary["grains"] = grains;
  summary["fill_relative_density"] = s.fill_relative_density;
  summary["max_relative_density"] = s.max_relative_density;
  summary["final_relative_density"] = s.final_relative_density;
  summary["max_axial_stress_Pa"] = s.max_axial_stress_Pa;
  summary["steps"] = s.steps;
  summary["max_inertial_number"] = s.max_inertial_number;
  summary["max_contact_strain"] = s.max_contact_strain;
  summary["mass_scaling"] = system.options().mass_scaling;
  summary["die_radius_m"] = die_radius;
  summary["packing_key"] = packing_input->key;
  {
    Json l{{"source", law_source}, {"variant", law::ToString(law.variant)}};
    auto fields = law::ParameterFields(law.parameters);
    const int used = law.variant == law::Variant::kPlastic ? law::kNumParameters : law::kFirstPlasticParameter;
    for (int i = 0; i < used; ++i) l[law::kParameterNames[i]] = *fields[i];
    // How contacts unload: the plastic pair term's fitted branch, or the memory's S.
    if (law.variant == law::Variant::kPlastic)
      l["unloading"] = "fitted pair term (recovery, unloading_exponent)";
    else
      l["unloading"] = "contact memory, unloading_stiffness_ratio " +
                       Json(system.options().unloading_stiffness_ratio).dump();
    summary["law"] = l;
  }
  summary["ns_per_particle_step"] = seconds * 1e9 / (static_cast<double>(s.steps) * grains);
  // Timings differ run to run: the engine leaves these out of data_sha256 and reproduce checks.
  summary["run_dependent_keys"] = Json::array({"ns_per_particle_step"});
  summary["warnings"] = warnings;
  return summary;
}

// ---------------------------------------------------------------------------------------------

const engine::ParamTable<CompareParams>& CompareTable() {
  using O = CompareParams;
  static const auto* table = &(*new engine::ParamTable<O>)
      .Add("reference", &O::reference,
           {.doc = "reference CSV: axial_stress_Pa, relative_density[, radial_to_axial_ratio]", .type = ParamType::kFile})
      .Add("max_density_rms_error", &O::max_density_rms_error, {.unit = "1", .minimum = 0.0, .doc = "threshold"})
      .Add("max_density_error", &O::max_density_error, {.unit = "1", .minimum = 0.0, .doc = "threshold"})
      .Add("max_heckel_relative_error", &O::max_heckel_relative_error,
           {.unit = "1", .minimum = 0.0, .doc = "threshold |P_y - P_y,ref|/P_y,ref"})
      .Add("max_stress_ratio_rms_error", &O::max_stress_ratio_rms_error, {.unit = "1", .minimum = 0.0, .doc = "threshold"})
      .Add("heckel_min_stress_Pa", &O::heckel_min_stress_Pa,
           {.unit = "Pa", .minimum = 0.0, .doc = "linear part of the Heckel plot: from"})
      .Add("heckel_max_stress_Pa", &O::heckel_max_stress_Pa,
           {.unit = "Pa", .minimum = 0.0, .doc = "linear part of the Heckel plot: to"});
  return *table;
}

class CompareStage final : public engine::StageKind {
 public:
  std::string name() const override { return "validate.compare"; }
  // 2: each check names its threshold and the parameter that holds it; without a stress-ratio
  // column there is no stress-ratio check (it was reported as passed).
  int version() const override { return 2; }
  std::string doc() const override {
    return "Compares a die compaction with reference data: density RMS/max error at the reference "
           "stresses, Heckel yield pressure, lateral/axial stress ratio; pass/fail by thresholds.";
  }
  std::vector<ParamSpec> params() const override { return CompareTable().Specs(); }
  std::vector<InputSpec> inputs() const override {
    InputSpec c;
    c.role = "compaction";
    c.kinds = {"validate.die_compaction"};
    c.doc = "the simulated compaction";
    return {c};
  }
  std::optional<std::string> Check(const Json& params) const override {
    if (!(params.at("heckel_max_stress_Pa").get<double>() > params.at("heckel_min_stress_Pa").get<double>()))
      return "heckel_max_stress_Pa: must exceed heckel_min_stress_Pa";
    return std::nullopt;
  }
  Json Run(engine::StageContext& ctx) const override {
    const engine::InputArtifact* input = ctx.Input("compaction");
    if (!input) throw TaskError("validate.compare: input `compaction` is missing");
    engine::ArtifactReader reader = input->Open();
    std::vector<double> axial = reader.ReadDoubles("axial_stress_Pa");
    std::vector<double> lateral = reader.ReadDoubles("lateral_stress_Pa");
    std::vector<double> density = reader.ReadDoubles("relative_density");
    std::vector<std::int64_t> phase = reader.ReadInts("phase");
    return CompareWithReference(ctx.params, axial, lateral, density, phase, ctx.artifact);
  }
};

}  // namespace

Json CompareWithReference(const Json& p, const std::vector<double>& axial_all,
                        const std::vector<double>& lateral_all, const std::vector<double>& density_all,
                        const std::vector<std::int64_t>& phase, engine::ArtifactWriter& artifact) {
  const CompareParams o = CompareTable().Read(p);
  const std::string& file = o.reference;
  const ReferenceTable ref = ReadReferenceCsv(file);
  const auto& ref_stress = ref.Column("axial_stress_Pa");
  const auto& ref_density = ref.Column("relative_density");
  // Loading branch only.
  std::vector<double> axial, ratio, density;
  for (std::size_t k = 0; k < axial_all.size(); ++k) {
    if (phase[k] != 0) continue;
    axial.push_back(axial_all[k]);
    density.push_back(density_all[k]);
    ratio.push_back(axial_all[k] > 0 ? lateral_all[k] / axial_all[k] : 0.0);
  }
  std::vector<double> sim_density(ref_stress.size(), std::numeric_limits<double>::quiet_NaN());
  std::vector<double> sim_ratio(ref_stress.size(), std::numeric_limits<double>::quiet_NaN());
  double sq = 0, max_err = 0, sq_ratio = 0;
  int used = 0, used_ratio = 0;
  const bool has_ratio = std::find(ref.columns.begin(), ref.columns.end(), "radial_to_axial_ratio") != ref.columns.end();
  for (std::size_t r = 0; r < ref_stress.size(); ++r) {
    const auto d = InterpolateFirstCrossing(axial, density, ref_stress[r]);
    if (!d) continue;
    sim_density[r] = *d;
    const double err = *d - ref_density[r];
    sq += err * err;
    max_err = std::max(max_err, std::abs(err));
    ++used;
    if (has_ratio) {
      const auto q = InterpolateFirstCrossing(axial, ratio, ref_stress[r]);
      if (q) {
        sim_ratio[r] = *q;
        const double e = *q - ref.Column("radial_to_axial_ratio")[r];
        sq_ratio += e * e;
        ++used_ratio;
      }
    }
  }
  const double lo = o.heckel_min_stress_Pa, hi = o.heckel_max_stress_Pa;
  const auto heckel_sim = FitHeckel(axial, density, lo, hi);
  const auto heckel_ref = FitHeckel(ref_stress, ref_density, lo, hi);
  Json metrics, thresholds;
  std::vector<std::string> notes;
  auto number_or_null = [](std::optional<double> v) { return v ? Json(*v) : Json(nullptr); };
  std::optional<double> rms, max_e, ratio_rms, heckel_err;
  if (used > 0) {
    rms = std::sqrt(sq / used);
    max_e = max_err;
  } else {
    notes.push_back("no reference stress lies within the simulated loading curve");
  }
  if (used_ratio > 0) ratio_rms = std::sqrt(sq_ratio / used_ratio);
  if (heckel_sim && heckel_ref)
    heckel_err = std::abs(heckel_sim->yield_pressure_Pa - heckel_ref->yield_pressure_Pa) / heckel_ref->yield_pressure_Pa;
  else
    notes.push_back("Heckel fit needs >= 3 points with a positive slope in the stress window");
  metrics["density_rms_error"] = number_or_null(rms);
  metrics["density_max_error"] = number_or_null(max_e);
  metrics["reference_points_used"] = used;
  metrics["reference_points"] = ref_stress.size();
  metrics["heckel_yield_pressure_Pa"] = heckel_sim ? Json(heckel_sim->yield_pressure_Pa) : Json(nullptr);
  metrics["heckel_yield_pressure_reference_Pa"] = heckel_ref ? Json(heckel_ref->yield_pressure_Pa) : Json(nullptr);
  metrics["heckel_relative_error"] = number_or_null(heckel_err);
  metrics["stress_ratio_rms_error"] = number_or_null(ratio_rms);
  thresholds["max_density_rms_error"] = o.max_density_rms_error;
  thresholds["max_density_error"] = o.max_density_error;
  thresholds["max_heckel_relative_error"] = o.max_heckel_relative_error;
  thresholds["max_stress_ratio_rms_error"] = o.max_stress_ratio_rms_error;
  // One check per metric: {"pass", "threshold", "parameter"} (the parameter that holds the
  // threshold), so that a report shows the metric, its value and its threshold in one row. A
  // metric that cannot be computed fails its check (nothing was shown to agree).
  Json checks;
  auto check = [&](const std::string& metric, const std::string& parameter, std::optional<double> value) {
    const double limit = thresholds.at(parameter).get<double>();
    checks[metric] = {{"pass", value.has_value() && *value <= limit}, {"threshold", limit}, {"parameter", parameter}};
  };
  check("density_rms_error", "max_density_rms_error", rms);
  check("density_max_error", "max_density_error", max_e);
  check("heckel_relative_error", "max_heckel_relative_error", heckel_err);
  if (has_ratio)
    check("stress_ratio_rms_error", "max_stress_ratio_rms_error", ratio_rms);
  else
    notes.push_back("the reference has no radial_to_axial_ratio column: the stress ratio is not checked");
  bool pass = true;
  for (auto& c : checks) pass = pass && c.at("pass").get<bool>();
  auto& a = artifact;
  a.WriteDoubles("reference/axial_stress_Pa", ref_stress);
  a.WriteDoubles("reference/relative_density", ref_density);
  a.WriteDoubles("simulated/relative_density_at_reference", sim_density);
  if (has_ratio) {
    a.WriteDoubles("reference/radial_to_axial_ratio", ref.Column("radial_to_axial_ratio"));
    a.WriteDoubles("simulated/stress_ratio_at_reference", sim_ratio);
  }
  std::vector<double> heckel_sim_y(axial.size());
  for (std::size_t k = 0; k < axial.size(); ++k)
    heckel_sim_y[k] = density[k] < 1.0 ? std::log(1.0 / (1.0 - density[k])) : std::numeric_limits<double>::quiet_NaN();
  a.WriteDoubles("simulated/axial_stress_Pa", axial);
  a.WriteDoubles("simulated/heckel_ln_1_over_porosity", heckel_sim_y);
  std::string label;
  for (const auto& c : ref.comments) label += (label.empty() ? "" : "\n") + c;
  a.SetAttribute("", "reference_label", label);
  Json summary;
  summary["metrics"] = metrics;
  summary["thresholds"] = thresholds;
  summary["checks"] = checks;
  summary["pass"] = pass;
  summary["reference"] = std::filesystem::path(file).filename().string();
  summary["reference_label"] = ref.comments.size() > 1 ? ref.comments[1] : (ref.comments.empty() ? "" : ref.comments[0]);
  summary["notes"] = notes;
  return summary;
}

dem::LawSetup LawFromObject(const Json& object, const std::string& where) {
  dem::LawSetup law;
  if (auto m = ReadLawObject(object, law)) throw UserError(where + ": " + *m);
  return law;
}

dem::LawSetup LawFromFitSummary(const Json& summary, const std::string& where) {
  if (!summary.contains("parameters") || !summary["parameters"].is_object())
    throw TaskError(where + ": summary has no \"parameters\" object");
  dem::LawSetup law;
  if (summary.contains("law")) {
    if (!summary["law"].is_string() || !law::VariantFromString(summary["law"].get<std::string>()))
      throw TaskError(where + ": summary.law must be \"seed\", \"variational\" or \"plastic\"");
    law.variant = *law::VariantFromString(summary["law"].get<std::string>());
  }
  // Every parameter of the law (law::kParameterNames); seed and variational fits leave out the
  // plastic pair term's, which they do not use.
  const Json& ps = summary["parameters"];
  const auto fields = law::ParameterFields(law.parameters);
  for (int i = 0; i < law::kNumParameters; ++i) {
    const std::string name = law::kParameterNames[i];
    // A, p, m, beta, and every plastic parameter of a plastic fit (fits write all of them).
    const bool required = i < 4 || (law.variant == law::Variant::kPlastic && i >= law::kFirstPlasticParameter);
    if (!ps.contains(name)) {
      if (required) throw TaskError(where + ": summary.parameters." + name + " is missing");
      continue;
    }
    const Json& entry = ps[name];
    if (!entry.is_object() || !entry.contains("value") || !entry["value"].is_number())
      throw TaskError(where + ": summary.parameters." + name + ".value is not a number");
    *fields[i] = entry["value"].get<double>();
  }
  if (auto m = CheckLawRanges(law)) throw TaskError(where + ": fitted summary.parameters." + *m);
  return law;
}

std::unique_ptr<engine::StageKind> MakeDieCompactionStage() { return std::make_unique<DieCompactionStage>(); }
std::unique_ptr<engine::StageKind> MakeCompareStage() { return std::make_unique<CompareStage>(); }

namespace {

// The dense benchmark packing of `mpdem bench dem` (and of the LAMMPS peer's data file).
struct BenchPacking {
  std::vector<double> x_m, y_m, z_m, radius_m;
  dem::Walls walls;
};

BenchPacking DenseBenchPacking(int grains, double radius_m) {
  // Body-centred cubic lattice, nearest neighbours at 0.98 diameters (contact strain 0.02):
  // 8 contacts per interior grain, solid fraction 0.680 / 0.98^3 = 0.72. (A simple cubic
  // lattice has 6 and left the benchmark at coordination 5.7 after the die surface.) The
  // lattice is built layer by layer along z, body-centre layers between corner layers, in a
  // cylinder of about equal height and diameter; the grains are in lattice order.
  const double spacing = 0.98 * 2.0 * radius_m;              // nearest-neighbour distance
  const double a = 2.0 * spacing / std::sqrt(3.0);           // cubic cell edge
  const double site_volume = 0.5 * a * a * a;                // two sites per cell
  const double die_radius = std::cbrt(grains * site_volume / (2.0 * kPi)) + a;
  const int across = static_cast<int>(2.0 * die_radius / a) + 2;
  BenchPacking b;
  Random rng(12345, 0x42454E43);
  const double rho_max = die_radius - radius_m * 0.99;  // wall contacts at strain 0.01
  for (int layer = 0; static_cast<int>(b.x_m.size()) < grains; ++layer) {
    const double shift = (layer % 2) * 0.5 * a;
    for (int j = 0; j < across && static_cast<int>(b.x_m.size()) < grains; ++j)
      for (int i = 0; i < across && static_cast<int>(b.x_m.size()) < grains; ++i) {
        const double x = (i - 0.5 * (across - 1)) * a + shift, y = (j - 0.5 * (across - 1)) * a + shift;
        if (std::sqrt(x * x + y * y) > rho_max) continue;
        b.x_m.push_back(x + rng.Uniform(-1, 1) * 0.002 * radius_m);
        b.y_m.push_back(y + rng.Uniform(-1, 1) * 0.002 * radius_m);
        b.z_m.push_back(radius_m * 0.99 + layer * 0.5 * a + rng.Uniform(-1, 1) * 0.002 * radius_m);
        b.radius_m.push_back(radius_m);
      }
  }
  double z_top = 0.0;
  for (double z : b.z_m) z_top = std::max(z_top, z);
  b.walls.cylinder_radius_m = die_radius;
  b.walls.bottom_z_m = 0.0;
  b.walls.ram_z_m = z_top + 0.99 * radius_m;
  return b;
}

// The plastic law of the benchmark: the default MCC grain's fit (pipelines/mcc.json,
// fit_plastic, nodes_across 24), so that the kernel is timed with the law the default pipeline
// runs.
dem::LawSetup BenchPlasticLaw() {
  dem::LawSetup law;
  law.variant = law::Variant::kPlastic;
  law.parameters = law::Parameters<double>{.A = 2.158, .p = 0.962, .m = 1.118, .beta = 0.0687,
                                           .hertz_scale = 0.750, .threshold = 0.5823,
                                           .pair_beta = 0.0503, .yield_ratio = 0.1221,
                                           .recovery = -0.235, .unloading_exponent = 1.044,
                                           .onset_smoothing = 0.00269, .pair_softening = 17.75};
  return law;
}

}  // namespace

int RunDemBench(const std::vector<std::string>& args, std::ostream& out) {
  int grains = 10000, steps = 200, threads = 1;
  bool json = false;
  std::string lammps_file, law_name = "seed";
  CLI::App app{"DEM force evaluation and time step per particle-step on a dense packing "
               "(body-centred cubic at 0.98 diameters) in a die",
               "mpdem bench dem"};
  app.add_option("--grains", grains, "grains in the packing")->check(CLI::Range(1, 100000000));
  app.add_option("--steps", steps, "time steps measured")->check(CLI::Range(1, 100000000));
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024));
  app.add_flag("--json", json, "print one JSON object");
  app.add_option("--law", law_name,
                 "seed: the default law_parameters; plastic: the plastic law at the default MCC "
                 "grain's fitted values (docs/validation.md)")
      ->check(CLI::IsMember({"seed", "plastic"}));
  app.add_option("--write-lammps", lammps_file, "also write the packing as a LAMMPS data file (the peer's input)");
  if (const auto status = engine::ParseBenchArgs(app, args, out)) return *status;
  const double radius = 5e-4;
  BenchPacking b = DenseBenchPacking(grains, radius);
  if (!lammps_file.empty()) {
    std::ofstream f(lammps_file);
    f << std::setprecision(17) << "mpdem bench dem packing: " << grains << " grains, R = " << radius << " m\n\n"
      << grains << " atoms\n1 atom types\n\n"
      << -b.walls.cylinder_radius_m - radius << " " << b.walls.cylinder_radius_m + radius << " xlo xhi\n"
      << -b.walls.cylinder_radius_m - radius << " " << b.walls.cylinder_radius_m + radius << " ylo yhi\n"
      << -radius << " " << b.walls.ram_z_m + radius << " zlo zhi\n\nAtoms # sphere\n\n";
    for (int i = 0; i < grains; ++i)
      f << i + 1 << " 1 " << 2.0 * b.radius_m[i] << " 1560 " << b.x_m[i] << " " << b.y_m[i] << " " << b.z_m[i] << "\n";
  }
  dem::Options options;
  options.mass_scaling = 1.0;  // real inertia, as the LAMMPS peer's (density 1560, no scaling)
  // The packing moves into the system (no second copy in the peak RSS).
  const dem::LawSetup law = law_name == "plastic" ? BenchPlasticLaw() : dem::LawSetup{};
  dem::System system(options, law, b.walls, std::move(b.x_m), std::move(b.y_m), std::move(b.z_m),
                     std::move(b.radius_m));
  system.Step(threads);  // warm-up: lists built, pages touched
  const engine::CoreProbe core = engine::ProbeCore();  // what this core delivers now
  const dem::PassSeconds before = system.pass_seconds();
  const auto start = std::chrono::steady_clock::now();
  for (int s = 0; s < steps; ++s) system.Step(threads);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const dem::PassSeconds& after = system.pass_seconds();
  const double per = 1e9 / (static_cast<double>(steps) * grains);  // seconds -> ns per particle-step
  const Json by_pass{{"neighbours", (after.neighbours - before.neighbours) * per},
                     {"strains", (after.strains - before.strains) * per},
                     {"law", (after.law - before.law) * per},
                     {"pairs", (after.pairs - before.pairs) * per},
                     {"grains", (after.grains - before.grains) * per}};
  const dem::Measures m = system.Measure();
  const double ns = seconds * 1e9 / (static_cast<double>(steps) * grains);
  const std::int64_t rss = engine::PeakRssBytes();
  if (json) {
    Json j{{"grains", grains},
           {"contacts", m.contacts},
           {"listed_pairs", system.listed_pair_count()},  // contacts + pairs within the skin
           {"coordination", m.coordination},
           {"steps", steps},
           {"threads", threads},
           {"law", law_name},
           {"ns_per_particle_step", ns},
           {"ns_per_particle_step_by_pass", by_pass},
           {"peak_rss_bytes", rss},
           {"array_bytes_per_grain", static_cast<double>(system.MemoryBytes()) / grains},
           {"neighbour_rebuilds", system.rebuilds() - 1},
           // The kernel's variant in use, its pow's included (MPDEM_SIMD may lower it; "scalar"
           // is the baseline x86-64 clone) and the kind of CPU: a figure names where it comes from.
           {"simd_variant", dem::VectorPowBackend()},
           {"cpu_kind", core.kind.Summary()},
           {"core", core.ToJson()},
           {"huge_page_heap", engine::HugePageHeapInUse()},
           {"die_radius_m", b.walls.cylinder_radius_m},
           {"ram_z_m", b.walls.ram_z_m}};
    out << j.dump() << "\n";
  } else {
    out << "dem (" << law_name << " law, SIMD variant " << dem::VectorPowBackend() << ", " << core.kind.Summary()
        << "): " << grains << " grains, " << m.contacts << " contacts (coordination " << m.coordination
        << "), " << steps << " steps, " << threads << " threads: " << ns << " ns per particle-step, peak RSS "
        << rss << " bytes (" << static_cast<double>(system.MemoryBytes()) / grains << " array bytes per grain)\n";
  }
  return 0;
}

void RegisterDemStages(engine::Registry& registry, engine::BenchRegistry& benches) {
  registry.Register(MakePackingStage());
  registry.Register(MakeDieCompactionStage());
  registry.Register(MakeCompareStage());
  benches.Register({"dem", "DEM kernel on a dense packing: --grains N --steps S --threads T [--json] [--write-lammps FILE]",
                    RunDemBench});
}

}  // namespace mpdem::validate
