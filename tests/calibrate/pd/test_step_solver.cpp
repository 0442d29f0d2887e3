// The load step solvers of the plate runs (docs/design.md §3.5): the force is the negative
// gradient of the step's incremental energy (what the conjugate gradient solver relies on), and
// ncg reaches the equilibrium adr reaches, at every step adr converges.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "mpdem/calibrate/pd/plate_confinement.h"

namespace mpdem::calibrate::pd {
namespace {

constexpr double kE = 5e9, kNu = 0.4;

LpsMaterial Material(double yield) {
  LpsMaterial m;
  m.bulk_modulus_Pa = kE / (3 * (1 - 2 * kNu));
  m.shear_modulus_Pa = kE / (2 * (1 + kNu));
  m.yield_stress_Pa = yield;
  return m;
}

// Incremental energy of the kernel at y: strain (with the stabilisation), repulsion and the
// trial's dissipation from the committed plastic state.
double IncrementalEnergy(LpsKernel& kernel, const std::vector<double>& y) {
  const LpsEnergies e = kernel.Energies(y, 1);
  return e.strain_J + e.repulsion_J + e.dissipation_J;
}

// Central differences of the incremental energy along random directions against -sum V F . d,
// on a compressed, sheared plastic grain with a committed plastic state, the finite dilatation,
// the non-affine stabilisation (active: the grain is under pressure) and the repulsion pairs.
TEST(StepSolver, ForceIsTheNegativeGradientOfTheIncrementalEnergy) {
  GrainOptions go;
  go.nodes_across = 8;
  go.lattice_perturbation = 0.1;
  const Grain g = BuildGrain(go);
  for (const double yield : {0.0, 190e6}) {
    LpsKernel kernel(g, Material(yield));
    ASSERT_TRUE(kernel.stabilized());
    // Committed state: 6% uniform compression and a shear of 12% (beyond yield when plastic).
    auto deformed = [&](double scale) {
      std::vector<double> y(g.position_m);
      for (int i = 0; i < g.nodes; ++i) {
        double* yi = &y[3 * i];
        const double x = yi[0], z = yi[2];
        for (int c = 0; c < 3; ++c) yi[c] *= 1.0 - 0.06 * scale;
        yi[0] += 0.12 * scale * z;
        yi[2] += 0.01 * scale * x;
      }
      return y;
    };
    std::vector<double> y = deformed(1.0);
    kernel.BuildShortRangePairs(y, 2.0 * g.spacing_m);
    kernel.CommitPlastic(y, 1);
    // Trial state beyond it, with a node-scale roughness so that every bond term varies.
    y = deformed(1.5);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (double& c : y) c += 0.02 * g.spacing_m * u(rng);
    kernel.BuildShortRangePairs(y, 2.0 * g.spacing_m);
    std::vector<double> force(y.size());
    kernel.ComputeForce(y, force, 1);
    if (yield > 0.0) {
      int yielded = 0;
      const auto& edp = kernel.plastic_extension();
      for (double e : edp) yielded += e != 0.0 ? 1 : 0;
      ASSERT_GT(yielded, 0) << "the committed state must be plastic somewhere";
    }
    for (int trial = 0; trial < 3; ++trial) {
      std::vector<double> d(y.size());
      for (double& c : d) c = u(rng);
      double analytic = 0.0;  // dE/ds along d = -sum_i V_i F_i . d_i
      for (int i = 0; i < g.nodes; ++i)
        for (int c = 0; c < 3; ++c) analytic -= g.volume_m3[i] * force[3 * i + c] * d[3 * i + c];
      const double h = 1e-6 * g.spacing_m;
      std::vector<double> plus(y), minus(y);
      for (std::size_t k = 0; k < y.size(); ++k) {
        plus[k] += h * d[k];
        minus[k] -= h * d[k];
      }
      const double numeric = (IncrementalEnergy(kernel, plus) - IncrementalEnergy(kernel, minus)) / (2 * h);
      std::printf("[ gradient yield %.0f MPa ] dE/ds analytic %.9e numeric %.9e\n", yield * 1e-6, analytic, numeric);
      EXPECT_NEAR(numeric, analytic, 1e-6 * std::abs(analytic)) << "yield " << yield << " direction " << trial;
    }
  }
}

// The default solver against adaptive dynamic relaxation on a small plastic grain: each step
// that adr converges converges with the default too, and their plate forces agree within 0.5%
// of the step's largest plate force (both stop at residual 1e-4 of the plate force).
TEST(StepSolver, DefaultMatchesAdaptiveDynamicRelaxationWithinHalfAPercent) {
  GrainOptions go;
  go.nodes_across = 10;
  const Grain g = BuildGrain(go);
  ASSERT_NE(PlateRunOptions{}.solver, StepSolver::kAdr);
  for (const char* loading : {"uniaxial", "triaxial", "ratio:0.5"}) {
    PlateRunOptions o;
    o.loading = ParseLoadingCase(loading);
    o.max_strain = 0.075;
    o.steps = 10;
    const PlateRunResult fast = RunPlateConfinement(g, Material(190e6), o);
    o.solver = StepSolver::kAdr;
    const PlateRunResult adr = RunPlateConfinement(g, Material(190e6), o);
    ASSERT_EQ(fast.steps, adr.steps) << loading;
    std::int64_t evaluations_fast = 0, evaluations_adr = 0;
    double worst = 0.0;
    for (int k = 0; k < adr.steps; ++k) {
      evaluations_fast += fast.force_evaluations[k];
      evaluations_adr += adr.force_evaluations[k];
      if (!adr.converged[k]) continue;
      EXPECT_TRUE(fast.converged[k]) << loading << " step " << k;
      double scale = 0.0, diff = 0.0;
      for (int a = 0; a < kPlates; ++a) {
        scale = std::max(scale, adr.plate_force_N[k * kPlates + a]);
        diff = std::max(diff, std::abs(fast.plate_force_N[k * kPlates + a] - adr.plate_force_N[k * kPlates + a]));
      }
      ASSERT_GT(scale, 0.0) << loading << " step " << k;
      worst = std::max(worst, diff / scale);
    }
    std::printf("[ %-9s ] force evaluations %s %lld, adr %lld; largest plate-force difference %.2e\n", loading,
                ToString(PlateRunOptions{}.solver).c_str(), static_cast<long long>(evaluations_fast),
                static_cast<long long>(evaluations_adr), worst);
    EXPECT_LT(worst, 0.005) << loading;
    EXPECT_EQ(fast.collapsed_at_strain.has_value(), adr.collapsed_at_strain.has_value()) << loading;
  }
}

}  // namespace
}  // namespace mpdem::calibrate::pd
