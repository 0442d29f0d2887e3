// `mpdem bench pd [--node-set cubic|shells] --nodes-across N --steps S --threads T --json`:
// times the PD force evaluation (theta pass + force pass) on a sphere, the figure compared with
// LAMMPS peri/lps in data/pd/README.md (tests/calibrate/pd/lammps/ has the peer's input).
#include "pd/pd_bench.h"

#include <CLI/CLI.hpp>
#include <cmath>
#include <iostream>

#include "mpdem/calibrate/pd/lps.h"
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
    out << "pd force evaluation: " << grain.nodes << " nodes, " << grain.bonds() << " bonds, "
        << threads << " thread(s): " << per_node << " ns per node-step, " << per_bond
        << " ns per bond (both passes)\n";
  return std::isfinite(checksum) ? 0 : 1;
}

}  // namespace

void RegisterPdBench(engine::BenchRegistry& benches) {
  benches.Register({"pd", "PD force evaluation (theta + force pass) per node-step, vs LAMMPS peri/lps", RunBench});
}

}  // namespace mpdem::calibrate::pd
