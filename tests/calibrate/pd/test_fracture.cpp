// Critical-stretch fracture of the LPS (calibrate/pd/lps.h): a bar of the cubic block pulled
// along x by the homogeneous stretch y = x + s x e_x. A bond of direction n then stretches by
// s_b = sqrt(1 + (2 s + s^2) n_x^2) - 1, so the bonds that break, the damage of every node, and
// the load the bar carries before and after are closed forms of the lattice.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "lps_block.h"
#include "mpdem/calibrate/pd/lps.h"

namespace mpdem::calibrate::pd {
namespace {

using namespace test_block;

constexpr double kCritical = 1e-3;

LpsMaterial Brittle() {
  LpsMaterial m = Material();
  m.critical_stretch = kCritical;
  return m;
}

// Unit direction component n_x of bond b of node i (reference configuration).
double DirectionX(const Grain& g, int i, std::int64_t b) {
  return (g.position_m[3 * g.neighbor[b]] - g.position_m[3 * i]) / g.bond_length_m[b];
}

double BondStretch(double s, double nx) { return std::sqrt(1.0 + (2.0 * s + s * s) * nx * nx) - 1.0; }

// Damage 1 - intact weight / total weight of node i once the stretch has reached s_max.
double PredictedDamage(const Grain& g, int i, double s_max) {
  double total = 0.0, lost = 0.0;
  for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
    const double sb = BondStretch(s_max, DirectionX(g, i, b));
    // The prediction must not hinge on rounding: no bond within 1e-6 of the critical stretch.
    EXPECT_GT(std::abs(sb - kCritical), 1e-6 * kCritical) << "bond " << b << " at s = " << s_max;
    total += g.BondWeight(b);
    if (sb > kCritical) lost += g.BondWeight(b);
  }
  return lost / total;
}

std::vector<double> Stretch(const Grain& g, double s) { return Deform(g, {s, 0, 0, 0, 0, 0, 0, 0, 0}); }

// Below the critical stretch no bond breaks; above it exactly the bonds whose stretch passed it
// are broken, at every node (surface nodes included), and the damage never heals: unloading
// keeps it and the broken bonds carry no force while the intact ones do.
TEST(LpsFracture, BondsBreakExactlyWhereTheirStretchPassesTheCriticalStretch) {
  Block b = MakeBlock(Influence::kOne, false);
  ASSERT_GT(b.interior.size(), 20u);
  LpsKernel kernel(b.grain, Brittle());
  std::vector<double> f(3 * b.grain.nodes);
  const auto check_damage = [&](double s_max, const char* where) {
    const std::vector<double> damage = kernel.NodeDamage();
    for (int i = 0; i < b.grain.nodes; ++i)
      ASSERT_NEAR(damage[i], PredictedDamage(b.grain, i, s_max), 1e-12) << where << ", node " << i;
  };
  for (const double factor : {0.5, 0.999}) {
    kernel.ComputeForce(Stretch(b.grain, factor * kCritical), f, 1);
    for (double d : kernel.NodeDamage()) ASSERT_EQ(d, 0.0) << "s = " << factor << " s_c";
  }
  // 1.001 s_c breaks the axial bonds only (n_x^2 = 1); 1.3 s_c also those with n_x^2 >= 0.8.
  double s_max = 0.0;
  for (const double factor : {1.001, 1.3, 2.0}) {
    s_max = factor * kCritical;
    kernel.ComputeForce(Stretch(b.grain, s_max), f, 1);
    check_damage(s_max, "loading");
  }
  const int centre = b.interior[b.interior.size() / 2];
  EXPECT_GT(kernel.NodeDamage()[centre], 0.2);
  EXPECT_LT(kernel.NodeDamage()[centre], 0.8);
  // Back to a small stretch: the damage stays; a broken bond's force state is zero.
  const std::vector<double> y = Stretch(b.grain, 0.5 * kCritical);
  kernel.ComputeForce(y, f, 1);
  check_damage(s_max, "unloaded");
  const std::vector<double> t = kernel.ForceState(centre, y);
  int broken = 0, intact = 0;
  for (std::int64_t k = b.grain.offset[centre]; k < b.grain.offset[centre + 1]; ++k) {
    const double nx = DirectionX(b.grain, centre, k);
    const double tk = t[k - b.grain.offset[centre]];
    if (BondStretch(s_max, nx) > kCritical) {
      EXPECT_EQ(tk, 0.0) << "broken bond " << k;
      ++broken;
    } else if (std::abs(nx) > 0.1) {
      EXPECT_NE(tk, 0.0) << "intact bond " << k;
      ++intact;
    }
  }
  EXPECT_GT(broken, 10);
  EXPECT_GT(intact, 10);
}

// Lattice closed form of the interior stress sigma_xx of the stretch s with the bonds of set
// `intact` (linear in s, from lps.h): theta = (3/m) sum w |xi| e, t = (3k theta/m) |xi| +
// alpha (e - theta |xi|/3), alpha = 15 mu/m, e = s |xi| n_x^2, sigma_xx = sum t |xi| n_x^2 w;
// m is the reference weighted volume (it keeps the broken bonds).
double LatticeStress(const Grain& g, int i, double s, double s_max) {
  const double m = g.weighted_volume[i];
  double acc = 0.0;
  for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
    const double nx = DirectionX(g, i, b), len = g.bond_length_m[b];
    if (BondStretch(s_max, nx) > kCritical) continue;
    acc += g.BondWeight(b) * len * s * len * nx * nx;
  }
  const double theta = 3.0 * acc / m, alpha = 15.0 * kMu / m;
  double sigma = 0.0;
  for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
    const double nx = DirectionX(g, i, b), len = g.bond_length_m[b];
    if (BondStretch(s_max, nx) > kCritical) continue;
    const double e = s * len * nx * nx;
    const double t = 3.0 * kK * theta / m * len + alpha * (e - theta * len / 3.0);
    sigma += t * len * nx * nx * g.BondWeight(b);
  }
  return sigma;
}

// The load the bar carries (interior sigma_xx times its cross-section) rises with the lattice's
// elastic closed form up to the critical stretch: the predicted breaking load. Past it the
// axial bonds are gone and the load falls to the closed form of the remaining bonds.
TEST(LpsFracture, BarCarriesThePredictedLoadUpToTheCriticalStretchAndLessBeyond) {
  Block b = MakeBlock(Influence::kOne, false, 15);
  LpsKernel kernel(b.grain, Brittle());
  std::vector<double> f(3 * b.grain.nodes);
  const double below = 0.999 * kCritical, above = 1.001 * kCritical;
  auto y = Stretch(b.grain, below);
  kernel.ComputeForce(y, f, 1);
  const double area = 14 * kH * 14 * kH;
  ASSERT_GT(b.interior.size(), 20u);
  double load_below = 0.0;
  for (int n : b.interior) {
    const double predicted = LatticeStress(b.grain, n, below, 0.0);
    const double sxx = Stress(b.grain, kernel, y, n)[0];
    // Geometric nonlinearity: relative O(s).
    EXPECT_NEAR(sxx / predicted, 1.0, 3 * kCritical) << "node " << n;
    load_below = sxx * area;
  }
  // The lattice value is the classical (k + 4 mu/3) s to the lattice's anisotropy.
  EXPECT_NEAR(load_below / ((kK + 4.0 / 3.0 * kMu) * below * area), 1.0, 0.2);
  y = Stretch(b.grain, above);
  kernel.ComputeForce(y, f, 1);
  for (int n : b.interior) {
    const double predicted = LatticeStress(b.grain, n, above, above);
    const double sxx = Stress(b.grain, kernel, y, n)[0];
    EXPECT_NEAR(sxx / predicted, 1.0, 3 * kCritical) << "node " << n;
    EXPECT_LT(sxx * area, 0.95 * load_below) << "node " << n;
  }
}

}  // namespace
}  // namespace mpdem::calibrate::pd
