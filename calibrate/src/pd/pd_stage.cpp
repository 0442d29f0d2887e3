// Stage kind pd.plate_confinement: one PD grain squeezed by up to 12 plates for one
// loading case; the artifact holds the plate curves (PlateCurves schema) that the fit reads.
#include <cmath>
#include <limits>
#include <sstream>

#include "mpdem/calibrate/pd/grain_params.h"
#include "mpdem/calibrate/pd/plate_confinement.h"
#include "mpdem/calibrate/plate_curves.h"
#include "mpdem/engine/error.h"
#include "mpdem/engine/param_table.h"
#include "pd/pd_bench.h"
#include "stages.h"

namespace mpdem::calibrate {

namespace {

using engine::Json;
using engine::ParamSpec;
using engine::ParamType;

// pd.plate_confinement's parameters: the grain (pd::GrainMaterialTable, shared with the other
// stages that build PD grains), the loading case and the solver's options (their member
// initialisers are the stage's defaults).
struct PdStageOptions {
  pd::GrainMaterialOptions material;
  Json loading_case = "triaxial";
  pd::PlateRunOptions run;
};

const engine::ParamTable<PdStageOptions>& PdParams() {
  using O = PdStageOptions;
  using R = pd::PlateRunOptions;
  static const auto* table = &(*new engine::ParamTable<O>)
      .Include(&O::material, pd::GrainMaterialTable())
      .Add("case", &O::loading_case,
           {.doc = "loading case: \"uniaxial\", \"triaxial\", \"ratio:L\" or 12 plate rates (null = absent)",
            .type = ParamType::kAny})
      .Add("max_strain", &O::run, &R::max_strain,
           {.unit = "1", .minimum = 0.0, .maximum = 0.9, .exclusive_minimum = true, .exclusive_maximum = true,
            .doc = "plate travel / R of a rate-1 plate at the last step"})
      .Add("steps", &O::run, &R::steps, {.minimum = 1, .doc = "load steps"})
      .AddEnum("solver", &O::run, &R::solver, {pd::StepSolver::kNewton, pd::StepSolver::kAdr}, &pd::ToString,
               {.doc = "load step solver: newton, inexact Newton-Krylov on the step's incremental energy "
                       "(3-6 x fewer force evaluations); adr, adaptive dynamic relaxation (docs/design.md §3.5)"})
      .Add("tolerance", &O::run, &R::tolerance,
           {.unit = "1", .minimum = 0.0, .maximum = 1.0, .exclusive_minimum = true, .exclusive_maximum = true,
            .doc = "a load step has converged when |residual force| / max plate force is below this"})
      .Add("max_iterations", &O::run, &R::max_iterations,
           {.minimum = 1, .doc = "solver iterations (newton: Krylov, adr: relaxation; one force evaluation each) per load "
                   "step before the step counts as unconverged"})
      .Add("collapse_bond_ratio", &O::run, &R::collapse_bond_ratio,
           {.unit = "1", .minimum = 0.0, .maximum = 1.0,
            .doc = "collapse when a bond's projected length falls below this fraction"})
      .Add("contact_radius_follows_stretch", &O::run, &R::contact_radius_follows_stretch,
           {.doc = "contact radius of a node h/2 times the cube root of its family's volume ratio J (the "
                   "half-spacing of material under a plate compresses with the node) instead of a fixed h/2"})
      .Add("contact_radius_stretch_onset", &O::run, &R::contact_radius_stretch_onset,
           {.unit = "1", .minimum = 0.5, .maximum = 1.0, .exclusive_minimum = true,
            .doc = "with contact_radius_follows_stretch, the radius is h/2 min(1, J^(1/3)/onset): it shrinks "
                   "only once the family's J^(1/3) falls below the onset (1: from the first compression)"})
      .Add("pressure_cap_Pa", &O::run, &R::pressure_cap_Pa,
           {.unit = "Pa", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "loading ends when the grain's mean pressure (virial of the plate forces) reaches this"})
      .Add("unload", &O::run, &R::unload,
           {.doc = "after loading, retract the plates until none carries force (unloading branch, residual strain)"});
  return *table;
}

struct PdSetup {
  PdStageOptions options;
  pd::LpsMaterial material;
  pd::PlateRunOptions run;
};

// Resolved params -> solver options. Throws UserError naming the parameter.
PdSetup Setup(const Json& p) {
  PdSetup s;
  s.options = PdParams().Read(p);
  const PdStageOptions& o = s.options;
  if (auto msg = o.material.Validate()) throw UserError(*msg);
  s.material = o.material.Material();
  s.run = o.run;
  s.run.loading = ParseLoadingCase(o.loading_case, "case");
  if (auto msg = s.run.Validate()) throw UserError(*msg);
  if (o.material.crush_pressure_Pa && *o.material.crush_pressure_Pa >= o.run.pressure_cap_Pa) {
    std::ostringstream m;
    m << "crush_pressure_Pa: " << *o.material.crush_pressure_Pa << " is not below pressure_cap_Pa " << o.run.pressure_cap_Pa
      << ": loading stops at the cap, so the pores would never start to close";
    throw UserError(m.str());
  }
  return s;
}

class PlateConfinementStage final : public engine::StageKind {
 public:
  std::string name() const override { return "pd.plate_confinement"; }
  // 7: the Newton-Krylov operator keeps the plate's stiffness for a node that chatters in and
  // out of contact (the equilibrium within the tolerance, fewer force evaluations).
  // 6: the contact radius follows the stretch below J^(1/3) 0.97, stabilisation gamma 0.2,
  // bonds engage the repulsion below 0.8 of their length (the confined force is p(V) A within
  // 10%), `bonded_repulsion_ratio`; tolerance 1e-5.
  // 5: the load steps are solved by inexact Newton-Krylov by default (`solver`; its
  // equilibrium differs from adaptive dynamic relaxation's within the tolerance), force
  // evaluations per step in the artifact.
  // 4: finite dilatation and non-affine stabilisation by default (no lattice collapse when
  // confined), the pressure cap, unloading, the porous crush; curves carry the step phase.
  int version() const override { return 7; }
  std::string doc() const override {
    return "Peridynamic single grain (linear peridynamic solid with finite dilatation and non-affine "
           "stabilisation, Mitchell plasticity, optional porous crush and critical-stretch fracture) "
           "squeezed quasi-statically by up to 12 rigid frictionless plates along the dodecahedron face "
           "normals, up to max_strain or the pressure cap, optionally unloaded; inexact Newton-Krylov "
           "(or adaptive dynamic relaxation) per load step, stiff-penalty plate contact (1000 x c_S h^3/delta), rigid-mode "
           "removal. Writes plate force vs distance per plate (PlateCurves schema, loading and "
           "unloading apart), mean pressure, energies, solver statistics and the final nodes.";
  }
  std::vector<ParamSpec> params() const override { return PdParams().Specs(); }
  std::vector<engine::InputSpec> inputs() const override { return {}; }

  std::optional<std::string> Check(const Json& params) const override {
    try {
      Setup(params);
    } catch (const UserError& e) {
      return std::string(e.what());
    }
    return std::nullopt;
  }

  Json Run(engine::StageContext& ctx) const override {
    const PdSetup s = Setup(ctx.params);
    const pd::Grain grain = pd::BuildGrain(s.options.material.grain);
    pd::PlateRunOptions run = s.run;
    run.threads = ctx.threads;
    std::ostringstream hello;
    hello << grain.nodes << " nodes, " << grain.bonds() << " bonds, case "
          << run.loading.name;
    ctx.log.Info(hello.str());
    const pd::PlateRunResult r = pd::RunPlateConfinement(
        grain, s.material, run, [&](const std::string& level, const std::string& msg) {
          if (level == "progress")
            ctx.log.Progress(std::stod(msg));
          else if (level == "warning")
            ctx.log.Warn(msg);
          else
            ctx.log.Info(msg);
        });

    auto& out = ctx.artifact;
    PlateCurves curves;
    curves.case_name = run.loading.name;
    curves.source = "pd";
    curves.SetMaterial(grain.radius_m, s.options.material.youngs_modulus_Pa, s.options.material.poisson_ratio);
    curves.present = run.loading.present;
    for (int a = 0; a < kPlates; ++a) curves.rate[a] = run.loading.present[a] ? run.loading.rate[a] : 0.0;
    curves.distance_m = r.plate_distance_m;
    curves.force_N = r.plate_force_N;
    curves.step_valid = r.valid;
    curves.step_phase.assign(r.phase.begin(), r.phase.end());
    curves.Write(out);

    const auto steps = static_cast<std::size_t>(r.steps);
    out.WriteDoubles("strain", r.strain, {steps});
    out.WriteDoubles("strain_energy_J", r.strain_energy_J, {steps});
    out.WriteDoubles("plastic_dissipation_J", r.plastic_dissipation_J, {steps});
    out.WriteDoubles("external_work_J", r.external_work_J, {steps});
    out.WriteDoubles("contact_energy_J", r.contact_energy_J, {steps});
    out.WriteInts("iterations", r.iterations, {steps});
    out.WriteInts("force_evaluations", r.force_evaluations, {steps});
    out.WriteDoubles("residual", r.residual, {steps});
    out.WriteDoubles("damage_fraction", r.damage_fraction, {steps});
    out.WriteDoubles("rotation_deg", r.rotation_deg, {steps});
    out.WriteDoubles("min_bond_ratio", r.min_bond_ratio, {steps});
    std::vector<std::int64_t> conv(steps);
    for (std::size_t k = 0; k < steps; ++k) conv[k] = r.converged[k] ? 1 : 0;
    out.WriteInts("converged", conv, {steps});
    out.WriteDoubles("mean_pressure_Pa", r.mean_pressure_Pa, {steps});
    out.WriteDoubles("grain_volume_m3", r.grain_volume_m3, {steps});
    out.WriteDoubles("residual_strain", std::vector<double>(r.residual_strain.begin(), r.residual_strain.end()),
                     {static_cast<std::size_t>(kPlates)});
    const auto n = static_cast<std::size_t>(grain.nodes);
    out.WriteDoubles("nodes/position_m", r.position_m, {n, 3});
    out.WriteDoubles("nodes/displacement_m", r.displacement_m, {n, 3});
    out.WriteDoubles("nodes/damage", r.damage, {n});
    out.WriteDoubles("nodes/dilatation", r.dilatation, {n});
    out.WriteDoubles("nodes/volume_m3", grain.volume_m3, {n});
    out.DeclarePointSet({"final_nodes", "nodes/position_m",
                         {"nodes/displacement_m", "nodes/damage", "nodes/dilatation", "nodes/volume_m3"},
                         static_cast<double>(r.steps)});
    out.SetAttribute("", "density_kg_per_m3", s.options.material.density_kg_per_m3);
    out.SetAttribute("", "yield_stress_Pa", s.material.yield_stress_Pa);
    out.SetAttribute("", "spacing_m", grain.spacing_m);
    out.SetAttribute("", "horizon_m", grain.horizon_m);
    out.SetAttribute("", "node_set", pd::ToString(s.options.material.grain.node_set));
    out.SetAttribute("", "nodes_across", static_cast<std::int64_t>(s.options.material.grain.nodes_across));

    int valid = 0;
    for (bool b : r.valid) valid += b ? 1 : 0;
    Json summary = {{"case", run.loading.name},
                    {"nodes", grain.nodes},
                    {"bonds", grain.bonds()},
                    {"max_force_N", r.max_force_N},
                    {"steps", r.steps},
                    {"valid_steps", valid},
                    {"unconverged_steps", r.unconverged_steps},
                    {"energy_balance_error", r.energy_balance_error},
                    {"max_rotation_deg", r.max_rotation_deg},
                    {"collapsed_at_strain", nullptr},
                    {"pressure_cap_at_strain", nullptr},
                    {"max_mean_pressure_Pa", 0.0}};
    if (r.collapsed_at_strain) summary["collapsed_at_strain"] = *r.collapsed_at_strain;
    if (r.pressure_cap_at_strain) summary["pressure_cap_at_strain"] = *r.pressure_cap_at_strain;
    for (int k = 0; k < r.steps; ++k)
      if (r.valid[k]) summary["max_mean_pressure_Pa"] = std::max(summary["max_mean_pressure_Pa"].get<double>(), r.mean_pressure_Pa[k]);
    if (run.unload) {
      Json residual = Json::array();
      for (int a = 0; a < kPlates; ++a)
        residual.push_back(std::isnan(r.residual_strain[a]) ? Json(nullptr) : Json(r.residual_strain[a]));
      summary["unloaded"] = r.unloaded;
      summary["residual_strain"] = residual;
      int loading_steps = 0;
      for (int ph : r.phase) loading_steps += ph == 0 ? 1 : 0;
      summary["loading_steps"] = loading_steps;
    }
    if (r.unconverged_steps > 0)
      ctx.log.Warn(std::to_string(r.unconverged_steps) +
                   " load steps did not reach the tolerance (marked invalid)");
    return summary;
  }
};

}  // namespace

void RegisterPdStages(engine::Registry& registry, engine::BenchRegistry& benches) {
  registry.Register(std::make_unique<PlateConfinementStage>());
  pd::RegisterPdBench(benches);
}

}  // namespace mpdem::calibrate
