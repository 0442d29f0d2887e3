// `mpdem bench pd [--node-set cubic|shells] --nodes-across N --steps S --threads T --json`:
// times the PD force evaluation (theta pass + force pass) on a sphere, the figure compared with
// LAMMPS peri/lps in data/pd/README.md (tests/calibrate/pd/lammps/ has the peer's input).
// `mpdem bench pd-solver [--nodes-across N] [--max-strain E] [--steps S] [--cases ...] --json`:
// runs each loading case with both load step solvers (newton and adr) on the stage's default
// grain and material and reports their iterations, force evaluations, wall time and the
// largest difference of their plate forces (docs/performance.md).
#include "pd/pd_bench.h"

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <limits>
#include <cmath>
#include <iostream>

#include "mpdem/calibrate/pd/lps.h"
#include "mpdem/calibrate/pd/plate_confinement.h"
#include "mpdem/engine/bench_args.h"

namespace mpdem::calibrate::pd {

namespace {

int RunBench(const std::vector<std::string>& args, std::ostream& out) {
  CLI::App app{"PD force evaluation (dilatation and force passes) per node-step and per bond", "mpdem bench pd"};
  std::string node_set = "cubic", influence = "inverse_length", dilatation = "linear";
  int nodes_across = 20, steps = 10, threads = 1;
  double yield_stress_Pa = 0.0, min_time_s = 0.5, stabilization = 0.0;
  bool json = false;
  app.add_option("--node-set", node_set, "cubic (LAMMPS lattice) or shells")->check(CLI::IsMember({"cubic", "shells"}));
  app.add_option("--nodes-across", nodes_across, "nodes across the diameter (20: radius 10 spacings)")->check(CLI::Range(4, 400));
  app.add_option("--steps", steps, "force evaluations per timed call")->check(CLI::Range(1, 100000));
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024));
  app.add_option("--influence", influence, "one or inverse_length (LAMMPS)")->check(CLI::IsMember({"one", "inverse_length"}));
  app.add_option("--yield-stress", yield_stress_Pa, "Pa; > 0 times the plastic kernel (three passes)");
  // Defaults: the model of LAMMPS peri/lps, the peer this figure is compared with; the stage's
  // defaults are --dilatation finite --stabilization 0.5.
  app.add_option("--dilatation", dilatation, "linear (LAMMPS peri/lps, default) or finite (the stage's default)")
      ->check(CLI::IsMember({"linear", "finite"}));
  app.add_option("--stabilization", stabilization, "gamma of the non-affine stabilisation (0: off, default)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--min-time", min_time_s, "seconds of timing per measurement");
  app.add_flag("--json", json, "print JSON");
  if (const auto status = engine::ParseBenchArgs(app, args, out)) return *status;
  GrainOptions go;
  go.node_set = *NodeSetFromString(node_set);
  go.nodes_across = nodes_across;
  go.influence = *InfluenceFromString(influence);
  if (auto msg = go.Validate()) {
    std::cerr << "mpdem bench pd: " << *msg << "\n";
    return 2;
  }
  const Grain grain = BuildGrain(go);
  LpsMaterial mat;
  const double E = 5e9, nu = 0.4;
  mat.bulk_modulus_Pa = E / (3 * (1 - 2 * nu));
  mat.shear_modulus_Pa = E / (2 * (1 + nu));
  mat.yield_stress_Pa = yield_stress_Pa;
  mat.dilatation = *DilatationFromString(dilatation);
  mat.stabilization = stabilization;
  LpsKernel kernel(grain, mat);
  // A non-trivial deformation (dilation plus shear) so that no branch is trivially skipped.
  std::vector<double> y(grain.position_m), force(y.size());
  for (int i = 0; i < grain.nodes; ++i) {
    y[3 * i] += 1e-3 * grain.position_m[3 * i] + 5e-4 * grain.position_m[3 * i + 1];
    y[3 * i + 1] += 1e-3 * grain.position_m[3 * i + 1];
    y[3 * i + 2] += 1e-3 * grain.position_m[3 * i + 2];
  }
  double checksum = 0.0;
  const engine::CoreProbe core = engine::ProbeCore();  // what this core delivers now
  const double ns = engine::MeasureNanosecondsPerCall(
      "pd_force", [&] {
        for (int s = 0; s < steps; ++s) kernel.ComputeForce(y, force, threads);
        checksum += force[0];
      },
      min_time_s);
  const double per_node = ns / (static_cast<double>(steps) * grain.nodes);
  const double per_bond = ns / (static_cast<double>(steps) * static_cast<double>(grain.bonds()));
  engine::Json result = {{"nodes", grain.nodes},
                         {"bonds", grain.bonds()},
                         {"ns_per_bond_update", per_bond},
                         {"ns_per_node_step", per_node},
                         {"peak_rss_bytes", engine::PeakRssBytes()},
                         {"threads", threads},
                         {"core", core.ToJson()},
                         // The PD kernel has one build for every CPU (no per-ISA clones).
                         {"simd_variant", "baseline x86-64 (one build)"},
                         {"cpu_kind", core.kind.Summary()},
                         {"huge_page_heap", engine::HugePageHeapInUse()},
                         {"node_set", node_set},
                         {"influence", influence},
                         {"plastic", yield_stress_Pa > 0},
                         {"dilatation", dilatation},
                         {"stabilization", stabilization},
                         {"bytes_per_bond", kernel.bytes_per_bond()}};
  if (json)
    out << result.dump() << "\n";
  else
    out << "pd force evaluation (" << core.kind.Summary() << "): " << grain.nodes << " nodes, " << grain.bonds() << " bonds, "
        << threads << " thread(s): " << per_node << " ns per node-step, " << per_bond
        << " ns per bond (both passes)\n";
  return std::isfinite(checksum) ? 0 : 1;
}

// Largest |F_newton - F_adr| over the present plates of a step, relative to the step's largest
// adr plate force, over the steps both solvers converged (NaN when they share none).
double MaxRelativeForceDifference(const PlateRunResult& a, const PlateRunResult& b, const LoadingCase& loading) {
  double worst = std::numeric_limits<double>::quiet_NaN();
  for (int k = 0; k < std::min(a.steps, b.steps); ++k) {
    if (!a.valid[k] || !b.valid[k]) continue;
    double scale = 0.0, diff = 0.0;
    for (int p = 0; p < kPlates; ++p) {
      if (!loading.present[p]) continue;
      scale = std::max(scale, std::abs(b.plate_force_N[k * kPlates + p]));
      diff = std::max(diff, std::abs(a.plate_force_N[k * kPlates + p] - b.plate_force_N[k * kPlates + p]));
    }
    if (scale > 0.0) worst = std::isnan(worst) ? diff / scale : std::max(worst, diff / scale);
  }
  return worst;
}

int RunSolverBench(const std::vector<std::string>& args, std::ostream& out) {
  CLI::App app{"Load step solvers of pd.plate_confinement (newton, adr): cost and plate-force agreement",
               "mpdem bench pd-solver"};
  // Defaults: the stage's grain shape and material (the MCC grain, yield 190 MPa) at a
  // resolution and strain that take minutes; the stage's load step size (0.3 / 40).
  int nodes_across = 12, steps = 20, threads = 1;
  double max_strain = 0.15;
  std::vector<std::string> cases = {"uniaxial", "triaxial", "ratio:0", "ratio:0.25", "ratio:0.5"};
  bool json = false;
  app.add_option("--nodes-across", nodes_across,
                 "nodes across the diameter (the stage's default is " + std::to_string(GrainOptions{}.nodes_across) + ")")
      ->check(CLI::Range(4, 200));
  app.add_option("--max-strain", max_strain, "plate travel / R at the last step")->check(CLI::Range(0.001, 0.6));
  app.add_option("--steps", steps, "load steps")->check(CLI::Range(1, 10000));
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024));
  app.add_option("--cases", cases, "loading cases (uniaxial, triaxial, ratio:L)");
  app.add_flag("--json", json, "print JSON");
  if (const auto status = engine::ParseBenchArgs(app, args, out)) return *status;
  GrainOptions go;
  go.nodes_across = nodes_across;
  if (auto msg = go.Validate()) {
    std::cerr << "mpdem bench pd-solver: " << *msg << "\n";
    return 2;
  }
  std::vector<LoadingCase> loadings;
  for (const auto& c : cases) {
    try {
      loadings.push_back(ParseLoadingCase(c, "--cases"));
    } catch (const std::exception& e) {
      std::cerr << "mpdem bench pd-solver: " << e.what() << "\n";
      return 2;
    }
  }
  const Grain grain = BuildGrain(go);
  LpsMaterial mat;  // the stage's defaults: finite dilatation, stabilisation 0.5
  const double E = 5e9, nu = 0.4;
  mat.bulk_modulus_Pa = E / (3 * (1 - 2 * nu));
  mat.shear_modulus_Pa = E / (2 * (1 + nu));
  mat.yield_stress_Pa = 190e6;
  const engine::CoreProbe core = engine::ProbeCore();
  engine::Json rows = engine::Json::array();
  bool all_finite = true;
  for (const LoadingCase& loading : loadings) {
    engine::Json row = {{"case", loading.name}};
    PlateRunResult results[2];
    const StepSolver solvers[2] = {StepSolver::kNewton, StepSolver::kAdr};
    for (int s = 0; s < 2; ++s) {
      PlateRunOptions o;
      o.loading = loading;
      o.solver = solvers[s];
      o.max_strain = max_strain;
      o.steps = steps;
      o.threads = threads;
      if (auto msg = o.Validate()) {
        std::cerr << "mpdem bench pd-solver: " << *msg << "\n";
        return 2;
      }
      const auto t0 = std::chrono::steady_clock::now();
      results[s] = RunPlateConfinement(grain, mat, o);
      const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::int64_t iterations = 0, evaluations = 0;
      for (int k = 0; k < results[s].steps; ++k) {
        iterations += results[s].iterations[k];
        evaluations += results[s].force_evaluations[k];
      }
      row[ToString(solvers[s])] = {{"iterations", iterations},
                                   {"force_evaluations", evaluations},
                                   {"wall_s", wall_s},
                                   {"steps", results[s].steps},
                                   {"unconverged_steps", results[s].unconverged_steps},
                                   {"collapsed", results[s].collapsed_at_strain.has_value()}};
    }
    const double diff = MaxRelativeForceDifference(results[0], results[1], loading);
    all_finite = all_finite && std::isfinite(diff);
    row["max_relative_force_difference"] = std::isnan(diff) ? engine::Json(nullptr) : engine::Json(diff);
    rows.push_back(row);
  }
  engine::Json result = {{"nodes", grain.nodes},  {"bonds", grain.bonds()}, {"nodes_across", nodes_across},
                         {"max_strain", max_strain}, {"steps", steps},     {"threads", threads},
                         {"core", core.ToJson()},  {"cases", rows}};
  if (json) {
    out << result.dump() << "\n";
  } else {
    out << "pd load step solvers: " << grain.nodes << " nodes, " << grain.bonds() << " bonds, " << steps
        << " steps to strain " << max_strain << ", " << threads << " thread(s), core " << core.ToJson().dump()
        << "\n| case | iterations newton / adr | force evaluations newton / adr | wall s newton / adr | "
           "max force difference |\n|---|---|---|---|---|\n";
    char line[256];
    for (const auto& row : rows) {
      const auto& a = row["newton"];
      const auto& b = row["adr"];
      std::snprintf(line, sizeof line, "| %s | %lld / %lld | %lld / %lld | %.2f / %.2f | %.2e |\n",
                    row["case"].get<std::string>().c_str(), a["iterations"].get<long long>(),
                    b["iterations"].get<long long>(), a["force_evaluations"].get<long long>(),
                    b["force_evaluations"].get<long long>(), a["wall_s"].get<double>(), b["wall_s"].get<double>(),
                    row["max_relative_force_difference"].is_null()
                        ? std::nan("")
                        : row["max_relative_force_difference"].get<double>());
      out << line;
    }
  }
  // 1: the solvers share no converged step in some case (nothing to compare).
  return all_finite ? 0 : 1;
}

}  // namespace

void RegisterPdBench(engine::BenchRegistry& benches) {
  benches.Register({"pd", "PD force evaluation (theta + force pass) per node-step, vs LAMMPS peri/lps", RunBench});
  benches.Register({"pd-solver",
                    "pd.plate_confinement load step solvers newton and adr: iterations, force evaluations, wall "
                    "time, plate-force difference",
                    RunSolverBench});
}

}  // namespace mpdem::calibrate::pd
