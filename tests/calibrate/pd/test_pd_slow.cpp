// Slow (ctest -L slow): the resolution study of data/pd/convergence.md. Runs every default
// loading case at nodes_across 12, 16, 20, 24, 28 with the default material (plastic) and
// prints the table; the plate force at eps 0.1 and 0.2 must change by < 5% between the two
// finest. (The whole study is hours on 2 cores: the table was made one row per process.)
// Environment overrides, so that one process can run one row (the study runs rows in parallel):
//   MPDEM_PD_CONVERGENCE_N="24 28"         resolutions (nodes_across); one value prints a row
//                                          and checks nothing
//   MPDEM_PD_CONVERGENCE_CASES="triaxial"  loading cases
//   MPDEM_PD_DELTA_OVER_R=0.3              fixed horizon delta/R (horizon_factor = 0.3 n / 2)
//                                          instead of the default horizon_factor 3 (delta = 3h)
//   MPDEM_PD_THREADS=1                     threads per run (default 2)
// and, for the two PdHighStrain tests, model variants:
//   MPDEM_PD_STABILIZATION=0.1             gamma of the non-affine stabilisation
//   MPDEM_PD_BONDED_REPULSION=0.8          bonded_repulsion_ratio
//   MPDEM_PD_CONTACT_ONSET=0.97            contact radius follows the stretch, with this onset
//   MPDEM_PD_CONTACT_FIXED=1               fixed contact radius
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <sstream>

#include "mpdem/calibrate/pd/plate_confinement.h"

namespace mpdem::calibrate::pd {
namespace {

constexpr double kE = 5e9, kNu = 0.4;

// The model variants of the environment (above) on top of the defaults.
void ApplyModelEnv(LpsMaterial& m, PlateRunOptions& o) {
  if (const char* env = std::getenv("MPDEM_PD_STABILIZATION")) m.stabilization = std::atof(env);
  if (const char* env = std::getenv("MPDEM_PD_BONDED_REPULSION")) m.bonded_repulsion_ratio = std::atof(env);
  if (const char* env = std::getenv("MPDEM_PD_CONTACT_ONSET")) {
    o.contact_radius_follows_stretch = true;
    o.contact_radius_stretch_onset = std::atof(env);
  }
  if (const char* env = std::getenv("MPDEM_PD_CONTACT_FIXED"); env && std::atoi(env) == 1)
    o.contact_radius_follows_stretch = false;
}

// Mean force of the rate-1 plates 0 and 6 at strain eps, linear between steps; NaN if the
// case did not reach it before collapse. Steps that are valid, or unconverged but before any
// collapse (residual above the tolerance after max_iterations), are used; *worst_residual
// receives the largest residual of the steps up to eps, so an unconverged step shows in the
// table instead of hiding the row.
double ForceAt(const PlateRunResult& r, double eps, double* worst_residual) {
  double prev_e = 0.0, prev_f = 0.0;
  *worst_residual = 0.0;
  for (int k = 0; k < r.steps; ++k) {
    const bool before_collapse = !r.collapsed_at_strain || r.strain[k] <= *r.collapsed_at_strain + 1e-12;
    if (!(r.valid[k] || before_collapse)) return NAN;
    *worst_residual = std::max(*worst_residual, r.residual[k]);
    const double f = 0.5 * (r.plate_force_N[k * kPlates] + r.plate_force_N[k * kPlates + 6]);
    if (r.strain[k] >= eps - 1e-12) return prev_f + (f - prev_f) * (eps - prev_e) / (r.strain[k] - prev_e);
    prev_e = r.strain[k];
    prev_f = f;
  }
  return NAN;
}

TEST(PdConvergence, PlateForceConvergesWithNodesAcross) {
  std::vector<int> ns = {12, 16, 20, 24, 28};
  if (const char* env = std::getenv("MPDEM_PD_CONVERGENCE_N")) {
    ns.clear();
    std::istringstream in(env);
    for (int n; in >> n;) ns.push_back(n);
  }
  std::vector<std::string> cases = {"uniaxial", "ratio:0", "ratio:0.25", "ratio:0.5", "triaxial"};
  if (const char* env = std::getenv("MPDEM_PD_CONVERGENCE_CASES")) {
    cases.clear();
    std::istringstream in(env);
    for (std::string c; in >> c;) cases.push_back(c);
  }
  const char* delta_env = std::getenv("MPDEM_PD_DELTA_OVER_R");
  const double delta_over_r = delta_env ? std::atof(delta_env) : 0.0;
  const char* threads_env = std::getenv("MPDEM_PD_THREADS");
  const int threads = threads_env ? std::atoi(threads_env) : 2;
  LpsMaterial m;
  m.bulk_modulus_Pa = kE / (3 * (1 - 2 * kNu));
  m.shear_modulus_Pa = kE / (2 * (1 + kNu));
  m.yield_stress_Pa = 190e6;
  std::printf("| case | n | hf | nodes | bonds | F(0.1) N | F(0.2) N | change 0.1 | change 0.2 | spread(0.1) | valid to | "
              "unconv. | worst residual to 0.1 / 0.2 | iterations | energy error | wall s |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& c : cases) {
    double prev1 = NAN, prev2 = NAN, last_change1 = NAN, last_change2 = NAN;
    for (const int n : ns) {
      GrainOptions go;
      go.nodes_across = n;
      if (delta_over_r > 0) go.horizon_factor = delta_over_r * n / 2.0;
      const Grain g = BuildGrain(go);
      PlateRunOptions o;
      o.loading = ParseLoadingCase(c);
      o.max_strain = 0.3;
      o.steps = 40;
      o.threads = threads;
      const auto t0 = std::chrono::steady_clock::now();
      const auto r = RunPlateConfinement(g, m, o);
      const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      double residual1 = 0.0, residual2 = 0.0;
      const double f1 = ForceAt(r, 0.1, &residual1), f2 = ForceAt(r, 0.2, &residual2);
      // Spread of the plates at the largest rate (rate 1) at eps 0.1: (max - min)/mean.
      double lo = 1e300, hi = 0, sum = 0;
      int cnt = 0;
      const int k = static_cast<int>(std::lround(0.1 / 0.3 * 40)) - 1;
      for (int a = 0; a < kPlates; ++a)
        if (o.loading.present[a] && o.loading.rate[a] == 1.0 && k < r.steps) {
          const double f = r.plate_force_N[k * kPlates + a];
          lo = std::min(lo, f);
          hi = std::max(hi, f);
          sum += f;
          ++cnt;
        }
      long iters = 0;
      for (auto it : r.iterations) iters += it;
      last_change1 = (f1 - prev1) / prev1;
      last_change2 = (f2 - prev2) / prev2;
      double valid_to = 0;
      for (int s = 0; s < r.steps; ++s)
        if (r.valid[s]) valid_to = r.strain[s];
      std::printf("| %s | %d | %.2f | %d | %ld | %.2f | %.2f | %+.1f%% | %+.1f%% | %.3f | %.3f | %d | %.1e / %.1e | %ld | %.2e | %.0f |\n",
                  c.c_str(), n, go.horizon_factor, g.nodes, static_cast<long>(g.bonds()), f1, f2, 100 * last_change1,
                  100 * last_change2, cnt ? (hi - lo) / (sum / cnt) : 0.0, valid_to, r.unconverged_steps, residual1,
                  std::isnan(f2) ? 0.0 : residual2, iters,
                  r.energy_balance_error, wall_s);
      std::fflush(stdout);
      prev1 = f1;
      prev2 = f2;
    }
    if (ns.size() < 2) continue;  // one row: nothing to compare
    EXPECT_LT(std::abs(last_change1), 0.05) << c;
    if (!std::isnan(last_change2)) {
      EXPECT_LT(std::abs(last_change2), 0.05) << c;
    }
  }
}

// The confined regime (docs/design.md §3.5): once the grain fills the dodecahedron of the plates
// (from eps ~ 0.09), the triaxial plate force is the grain's pressure at the cell volume times
// the face area, F = p(V) A, V = 5.5503 r^3, A = 1.3876 r^2, r = R (1 - eps), where p(V) is the
// same PD grain's pressure under uniform compression: within 10% at eps 0.15 and 0.2, elastic
// and plastic, at the default resolution (MPDEM_PD_CONVERGENCE_N overrides). What it takes: the
// contact radius that follows the stretch, gamma 0.2 and bonds engaging the repulsion below 0.8
// of their length (a fixed radius, gamma 0.5 and 0.9 gave 1.56 / 1.44 at n = 12, elastic;
// docs/design.md §3.5, data/pd/README.md).
TEST(PdHighStrain, ConfinedTriaxialForceIsPressureTimesFaceArea) {
  GrainOptions go;
  if (const char* n_env = std::getenv("MPDEM_PD_CONVERGENCE_N")) go.nodes_across = std::atoi(n_env);
  const Grain g = BuildGrain(go);
  double v0 = 0.0;
  for (double v : g.volume_m3) v0 += v;
  for (const double yield : {0.0, 190e6}) {
    PlateRunOptions o;
    o.loading = ParseLoadingCase("triaxial");
    o.max_strain = 0.2;
    o.steps = 16;
    o.pressure_cap_Pa = 1e15;
    o.threads = 2;
    LpsMaterial m;
    m.bulk_modulus_Pa = kE / (3 * (1 - 2 * kNu));
    m.shear_modulus_Pa = kE / (2 * (1 + kNu));
    m.yield_stress_Pa = yield;
    ApplyModelEnv(m, o);
    const auto r = RunPlateConfinement(g, m, o);
    ASSERT_EQ(r.steps, 16);
    ASSERT_FALSE(r.collapsed_at_strain.has_value());
    for (const int k : {11, 15}) {  // eps 0.15 and 0.2
      ASSERT_TRUE(r.valid[k]);
      const double inradius = g.radius_m * (1.0 - r.strain[k]);
      const double p = UniformCompressionPressure(g, m, DodecahedronVolume(inradius) / v0);
      double force = 0.0;
      for (int a = 0; a < kPlates; ++a) force += r.plate_force_N[k * kPlates + a] / kPlates;
      const double ratio = force / (p * DodecahedronFaceArea(inradius));
      std::printf("[ confined n=%d yield %.0f MPa ] eps %.4f  p(V) %.3f GPa  F/(p A) %.3f  virial p %.3f GPa\n",
                  go.nodes_across, yield * 1e-6, r.strain[k], p * 1e-9, ratio, r.mean_pressure_Pa[k] * 1e-9);
      EXPECT_NEAR(ratio, 1.0, 0.1) << "eps " << r.strain[k] << " yield " << yield;
    }
  }
}

// Every default loading case, elastic and plastic, at the default resolution reaches
// max_strain 0.3 or the pressure cap with every step converged and no collapse
// (docs/design.md §3.5). MPDEM_PD_CONVERGENCE_CASES, MPDEM_PD_CONVERGENCE_N (one value) and
// MPDEM_PD_THREADS select as above; MPDEM_PD_YIELDS="0 190e6" the materials.
TEST(PdHighStrain, EveryCaseReachesMaxStrainOrTheCapWithoutCollapse) {
  std::vector<std::string> cases = {"uniaxial", "ratio:0", "ratio:0.25", "ratio:0.5", "triaxial"};
  if (const char* env = std::getenv("MPDEM_PD_CONVERGENCE_CASES")) {
    cases.clear();
    std::istringstream in(env);
    for (std::string c; in >> c;) cases.push_back(c);
  }
  std::vector<double> yields = {0.0, 190e6};
  if (const char* env = std::getenv("MPDEM_PD_YIELDS")) {
    yields.clear();
    std::istringstream in(env);
    for (double y; in >> y;) yields.push_back(y);
  }
  const char* n_env = std::getenv("MPDEM_PD_CONVERGENCE_N");
  const char* threads_env = std::getenv("MPDEM_PD_THREADS");
  GrainOptions go;
  if (n_env) go.nodes_across = std::atoi(n_env);
  const Grain g = BuildGrain(go);
  std::printf("| case | yield MPa | n | ends at eps | by | mean p GPa | unconv. | iterations | energy error | wall s |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
  for (const double yield : yields)
    for (const auto& c : cases) {
      LpsMaterial m;
      m.bulk_modulus_Pa = kE / (3 * (1 - 2 * kNu));
      m.shear_modulus_Pa = kE / (2 * (1 + kNu));
      m.yield_stress_Pa = yield;
      PlateRunOptions o;
      o.loading = ParseLoadingCase(c);
      o.threads = threads_env ? std::atoi(threads_env) : 2;
      ApplyModelEnv(m, o);
      const auto t0 = std::chrono::steady_clock::now();
      const auto r = RunPlateConfinement(g, m, o);
      const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      long iters = 0;
      for (auto it : r.iterations) iters += it;
      const char* by = r.collapsed_at_strain ? "collapse" : r.pressure_cap_at_strain ? "pressure cap" : "max_strain";
      std::printf("| %s | %.0f | %d | %.4f | %s | %.2f | %d | %ld | %.1e | %.0f |\n", c.c_str(), yield * 1e-6,
                  go.nodes_across, r.strain.back(), by, r.mean_pressure_Pa.back() * 1e-9, r.unconverged_steps, iters,
                  r.energy_balance_error, wall_s);
      std::fflush(stdout);
      EXPECT_FALSE(r.collapsed_at_strain.has_value()) << c << " yield " << yield;
      EXPECT_EQ(r.unconverged_steps, 0) << c << " yield " << yield;
      EXPECT_TRUE(r.pressure_cap_at_strain.has_value() || r.steps == o.steps) << c;
    }
}

}  // namespace
}  // namespace mpdem::calibrate::pd
