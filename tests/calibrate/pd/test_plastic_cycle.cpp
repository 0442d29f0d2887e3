// Mitchell plasticity of the LPS (calibrate/pd/lps.h) through a uniaxial-stress load, unload,
// reload cycle of the cubic block, against the elastic-perfectly-plastic (J2) closed form.
//
// Uniaxial stress sigma along x, small strain: elastic eps_lat = -nu eps while sigma = E eps <
// sigma_Y; on the yield plateau sigma = sigma_Y, the plastic strain eps_p = eps - sigma_Y/E is
// deviatoric (plastic incompressibility) and eps_lat = -nu sigma_Y/E - eps_p/2; unloading by
// d eps is elastic (sigma = sigma_Y - E d eps) and reaches sigma = 0 at d eps = sigma_Y/E,
// leaving the residual strain eps_p diag(1, -1/2, -1/2). The deviatoric strain stays along one
// direction throughout, so the radial return of the state is exact for any step size, and the
// committed plastic extension of a bond is the closed form e^dp = |xi| n . eps_p n.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "lps_block.h"
#include "mpdem/calibrate/pd/lps.h"

namespace mpdem::calibrate::pd {
namespace {

using namespace test_block;

constexpr double kYield = 5e6;  // sigma_Y / E = 1e-3: strains small enough to be linear
constexpr double kYieldStrain = kYield / kE;

// The closed-form deformation at axial strain eps with plastic strain eps_p (both along x).
std::array<double, 9> UniaxialStress(double eps, double eps_p) {
  const double elastic = eps - eps_p;
  const double lateral = -kNu * elastic - 0.5 * eps_p;
  return {eps, 0, 0, 0, lateral, 0, 0, 0, lateral};
}

struct Cycle {
  Block block = MakeBlock(Influence::kOne, true);
  LpsKernel kernel{block.grain, Material(kYield)};
  std::vector<double> y, f = std::vector<double>(3 * block.grain.nodes);
  // One load step: trial return at the deformation, commit, and the force state of the
  // committed state (ForceState reflects the last ComputeForce, not a later commit); returns
  // the dissipation increment.
  double Step(const std::array<double, 9>& grad) {
    y = Deform(block.grain, grad);
    kernel.ComputeForce(y, f, 1);
    const double d = kernel.CommitPlastic(y, 1);
    kernel.ComputeForce(y, f, 1);
    return d;
  }
  // Largest |sigma_ij - want_ij| over interior nodes, with want = diag(sigma_xx, 0, 0).
  double WorstDeviation(double sigma_xx) const {
    double worst = 0.0;
    for (int n : block.interior) {
      const auto s = Stress(block.grain, kernel, y, n);
      for (int k = 0; k < 9; ++k) worst = std::max(worst, std::abs(s[k] - (k == 0 ? sigma_xx : 0.0)));
    }
    return worst;
  }
};

TEST(LpsPlasticCycle, UniaxialCycleFollowsElasticPerfectlyPlasticClosedForm) {
  Cycle c;
  ASSERT_GT(c.block.interior.size(), 20u);
  // The lattice's yield stress along this path is sigma_Y to its anisotropy (3 % in
  // LpsPlasticity.BeyondYieldInteriorNodesSitOnTheYieldSurface): stresses to 5 % of sigma_Y.
  const double tol = 0.05 * kYield;
  // Load in 40 steps to 4 sigma_Y/E: elastic to 0.9 sigma_Y/E (no dissipation), then the plateau.
  const double eps_max = 4.0 * kYieldStrain;
  double plastic_increment = 0.0;  // dissipation of the last loading step
  for (int k = 1; k <= 40; ++k) {
    const double eps = eps_max * k / 40;
    const double eps_p = std::max(0.0, eps - kYieldStrain);
    const double d = c.Step(UniaxialStress(eps, eps_p));
    plastic_increment = d;
    const double sigma = std::min(kE * eps, kYield);
    if (eps < 0.9 * kYieldStrain) {
      EXPECT_EQ(d, 0.0) << "elastic step " << k;
    } else if (eps > 1.1 * kYieldStrain) {
      EXPECT_GT(d, 0.0) << "plastic step " << k;
    }
    EXPECT_LT(c.WorstDeviation(sigma), tol) << "loading step " << k << ", eps " << eps;
  }
  const auto at_peak = Stress(c.block.grain, c.kernel, c.y, c.block.interior[0]);
  const std::vector<double> edp_peak = c.kernel.plastic_extension();
  // Unload elastically to zero stress: no plastic increment, stress E (eps - eps_p) - E d eps.
  const double eps_p = eps_max - kYieldStrain;
  for (int k = 1; k <= 20; ++k) {
    const double eps = eps_max - kYieldStrain * k / 20;
    EXPECT_EQ(c.Step(UniaxialStress(eps, eps_p)), 0.0) << "unloading step " << k;
    EXPECT_LT(c.WorstDeviation(kE * (eps - eps_p)), tol) << "unloading step " << k;
  }
  EXPECT_EQ(c.kernel.plastic_extension(), edp_peak);
  // The residual plastic strain: e^dp of interior bonds against |xi| n . eps_p n with
  // eps_p diag(1, -1/2, -1/2), to the same 5 % (of the axial value).
  const Grain& g = c.block.grain;
  const std::vector<double>& edp = c.kernel.plastic_extension();
  for (int n : c.block.interior)
    for (std::int64_t b = g.offset[n]; b < g.offset[n + 1]; ++b) {
      double xi[3];
      for (int k = 0; k < 3; ++k) xi[k] = g.position_m[3 * g.neighbor[b] + k] - g.position_m[3 * n + k];
      const double len = g.bond_length_m[b];
      const double want = eps_p * (xi[0] * xi[0] - 0.5 * (xi[1] * xi[1] + xi[2] * xi[2])) / len;
      ASSERT_NEAR(edp[b], want, 0.05 * eps_p * len) << "node " << n << ", bond " << b;
    }
  // Reload elastically to the peak: no plastic increment (at the peak itself, on the yield
  // surface, at most rounding), and the peak state again.
  for (int k = 1; k <= 20; ++k) {
    const double eps = eps_max - kYieldStrain + kYieldStrain * k / 20;
    const double d = c.Step(UniaxialStress(eps, eps_p));
    if (k < 20)
      EXPECT_EQ(d, 0.0) << "reloading step " << k;
    else
      EXPECT_LT(d, 1e-9 * plastic_increment);
  }
  const auto reloaded = Stress(c.block.grain, c.kernel, c.y, c.block.interior[0]);
  for (int k = 0; k < 9; ++k) EXPECT_NEAR(reloaded[k], at_peak[k], 1e-9 * kYield) << "component " << k;
  // Beyond the peak the plateau goes on: yielding again at once.
  EXPECT_GT(c.Step(UniaxialStress(eps_max * 1.05, eps_max * 1.05 - kYieldStrain)), 0.0);
  EXPECT_LT(c.WorstDeviation(kYield), tol);
}

}  // namespace
}  // namespace mpdem::calibrate::pd
