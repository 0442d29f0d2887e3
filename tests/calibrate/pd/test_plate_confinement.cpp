// Plate runs at small resolution (seconds): energy balance, contact numerics, symmetry,
// rotation, thread independence and the small-strain Hertz comparison (data/pd/README.md).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "mpdem/calibrate/pd/plate_confinement.h"

namespace mpdem::calibrate::pd {
namespace {

constexpr double kE = 5e9, kNu = 0.4;

LpsMaterial Material(double yield = 0.0) {
  LpsMaterial m;
  m.bulk_modulus_Pa = kE / (3 * (1 - 2 * kNu));
  m.shear_modulus_Pa = kE / (2 * (1 + kNu));
  m.yield_stress_Pa = yield;
  return m;
}

Grain SmallGrain(NodeSet set = NodeSet::kShells, int n = 8, double perturbation = 0.0) {
  GrainOptions o;
  o.node_set = set;
  o.nodes_across = n;
  o.lattice_perturbation = perturbation;
  return BuildGrain(o);
}

PlateRunOptions Options(const std::string& loading, double max_strain, int steps) {
  PlateRunOptions o;
  o.loading = ParseLoadingCase(loading.front() == '[' ? engine::Json::parse(loading) : engine::Json(loading));
  o.max_strain = max_strain;
  o.steps = steps;
  return o;
}

int LastValid(const PlateRunResult& r) {
  int last = -1;
  for (int k = 0; k < r.steps; ++k)
    if (r.valid[k]) last = k;
  return last;
}

TEST(PlateConfinement, ElasticEnergyBalanceAndSmallContactEnergy) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);  // at n = 8 one elastic step relaxes too slowly
  for (const char* loading : {"uniaxial", "ratio:0.5"}) {
    const auto r = RunPlateConfinement(g, Material(), Options(loading, 0.12, 24));
    EXPECT_EQ(r.unconverged_steps, 0) << loading;
    const int last = LastValid(r);
    ASSERT_EQ(last, r.steps - 1) << loading;
    std::printf("[ elastic %-9s] energy balance error %.3e, contact/strain energy %.3e\n", loading,
                r.energy_balance_error, r.contact_energy_J[last] / r.strain_energy_J[last]);
    EXPECT_LT(std::abs(r.energy_balance_error), 0.01) << loading;
    EXPECT_LT(r.contact_energy_J[last], 0.01 * r.strain_energy_J[last]) << loading;
    EXPECT_EQ(r.plastic_dissipation_J[last], 0.0);
  }
}

TEST(PlateConfinement, PlasticEnergyBalanceWithPositiveDissipation) {
  const Grain g = SmallGrain();
  const auto r = RunPlateConfinement(g, Material(190e6), Options("uniaxial", 0.08, 16));
  const int last = LastValid(r);
  ASSERT_EQ(last, r.steps - 1);
  std::printf("[ plastic uniaxial ] energy balance error %.3e, dissipation/work %.3f\n",
              r.energy_balance_error, r.plastic_dissipation_J[last] / r.external_work_J[last]);
  EXPECT_LT(std::abs(r.energy_balance_error), 0.02);
  EXPECT_GT(r.plastic_dissipation_J[last], 0.0);
  for (int k = 1; k < r.steps; ++k) EXPECT_GE(r.plastic_dissipation_J[k], r.plastic_dissipation_J[k - 1]);
  EXPECT_LT(r.contact_energy_J[last], 0.01 * r.strain_energy_J[last]);
}

TEST(PlateConfinement, TenTimesStifferPenaltyChangesForcesByUnderTwoPercent) {
  const Grain g = SmallGrain();
  auto soft = Options("ratio:0.5", 0.06, 6), stiff = soft;
  stiff.contact_stiffness_factor = 10 * soft.contact_stiffness_factor;
  const auto a = RunPlateConfinement(g, Material(), soft);
  const auto b = RunPlateConfinement(g, Material(), stiff);
  ASSERT_EQ(a.steps, b.steps);
  double worst = 0.0;
  for (int k = 0; k < a.steps; ++k)
    for (int p = 0; p < kPlates; ++p) {
      const double fa = a.plate_force_N[k * kPlates + p], fb = b.plate_force_N[k * kPlates + p];
      if (fb > 0.1 * b.max_force_N) worst = std::max(worst, std::abs(fa - fb) / fb);
    }
  std::printf("[ penalty x10 ] largest relative plate-force change %.4f\n", worst);
  EXPECT_LT(worst, 0.02);
  EXPECT_LT(b.max_penetration_m, a.max_penetration_m);
}

// The relaxation mass is a solver detail: carrying the penalty mass along the plate normals
// (default) or isotropically must give the same converged plate forces (to the tolerance).
TEST(PlateConfinement, ContactMassAlongNormalsDoesNotChangeTheAnswer) {
  const Grain g = SmallGrain();
  auto along = Options("ratio:0.5", 0.04, 4), iso = along;
  iso.anisotropic_contact_mass = false;
  const auto a = RunPlateConfinement(g, Material(190e6), along);
  const auto b = RunPlateConfinement(g, Material(190e6), iso);
  ASSERT_EQ(a.steps, b.steps);
  EXPECT_EQ(a.unconverged_steps, 0);
  EXPECT_EQ(b.unconverged_steps, 0);
  double worst = 0.0;
  long ia = 0, ib = 0;
  for (int k = 0; k < a.steps; ++k) {
    ia += a.iterations[k];
    ib += b.iterations[k];
    for (int p = 0; p < kPlates; ++p) {
      const double fa = a.plate_force_N[k * kPlates + p], fb = b.plate_force_N[k * kPlates + p];
      if (fb > 0.1 * b.max_force_N) worst = std::max(worst, std::abs(fa - fb) / fb);
    }
  }
  std::printf("[ contact mass ] along normals %ld iterations, isotropic %ld; largest force change %.2e\n", ia, ib, worst);
  EXPECT_LT(worst, 2e-3);
}

TEST(PlateConfinement, TriaxialCubicForcesShareTheLatticeSymmetry) {
  const Grain g = SmallGrain(NodeSet::kCubic, 10);  // n = 8: steps 4-5 do not converge
  const auto r = RunPlateConfinement(g, Material(), Options("triaxial", 0.06, 6));
  for (int k = 0; k < r.steps; ++k) {
    double lo = 1e300, hi = 0.0;
    for (int p = 0; p < kPlates; ++p) {
      lo = std::min(lo, r.plate_force_N[k * kPlates + p]);
      hi = std::max(hi, r.plate_force_N[k * kPlates + p]);
    }
    if (hi > 0) {
      EXPECT_LT((hi - lo) / hi, 1e-3) << "step " << k;
    }
  }
  EXPECT_GT(r.max_force_N, 0.0);
}

TEST(PlateConfinement, NetRotationStaysUnderOneDegreeWithPerturbation) {
  // Triaxial only to 0.08: a solid sphere fills the dodecahedron at eps ~ 0.09
  // (docs/design.md §3.4) and at this resolution the plastic triaxial grain is crushed at the plate edges soon after
  // (n = 10 with this perturbation: relaxation stuck at eps 0.10, collapse at 0.11), which
  // CollapseEndsTheCaseAtTheLastValidStep covers. Every step up to there must converge.
  const Grain g = SmallGrain(NodeSet::kShells, 8, 0.2);
  for (const char* loading : {"uniaxial", "triaxial", "ratio:0"}) {
    const bool triaxial = std::string(loading) == "triaxial";
    const auto r = RunPlateConfinement(g, Material(190e6), Options(loading, triaxial ? 0.08 : 0.12, triaxial ? 8 : 12));
    std::printf("[ rotation %-9s] max %.4f deg\n", loading, r.max_rotation_deg);
    EXPECT_LT(r.max_rotation_deg, 1.0) << loading;
    EXPECT_EQ(r.unconverged_steps, 0) << loading;
    EXPECT_FALSE(r.collapsed_at_strain.has_value()) << loading;
  }
}

TEST(PlateConfinement, BitwiseIdenticalForOneAndTwoThreads) {
  const Grain g = SmallGrain(NodeSet::kShells, 8, 0.1);
  auto o = Options("ratio:0.25", 0.06, 4);
  const auto a = RunPlateConfinement(g, Material(190e6), o);
  o.threads = 2;
  const auto b = RunPlateConfinement(g, Material(190e6), o);
  EXPECT_EQ(a.plate_force_N, b.plate_force_N);
  EXPECT_EQ(a.strain_energy_J, b.strain_energy_J);
  EXPECT_EQ(a.plastic_dissipation_J, b.plastic_dissipation_J);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.position_m, b.position_m);
}

// Hertz: F = (4/3) E/(1 - nu^2) R^2 eps^(3/2) for a sphere between two rigid plates, each plate
// advancing eps R. Coarse PD grains are stiffer at the very first contact (a few nodes carry the
// load); the ratio and its trend with n are in data/pd/README.md.
double HertzRatio(const Grain& g, const PlateRunResult& r, int k) {
  const double hertz = 4.0 / 3.0 * kE / (1 - kNu * kNu) * g.radius_m * g.radius_m * std::pow(r.strain[k], 1.5);
  return 0.5 * (r.plate_force_N[k * kPlates] + r.plate_force_N[k * kPlates + 6]) / hertz;
}

TEST(PlateConfinement, UniaxialSmallStrainIsNearHertz) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);
  const auto r = RunPlateConfinement(g, Material(), Options("uniaxial", 0.04, 8));
  for (int k = 3; k < r.steps; ++k) {
    const double eps = r.strain[k], ratio = HertzRatio(g, r, k);
    std::printf("[ hertz n=10 ] eps %.3f  F_pd/F_hertz %.3f\n", eps, ratio);
    // Measured 1.055-1.242 at eps 0.02-0.04 (data/pd/README.md): the coarse grain is stiffer
    // than Hertz once a few nodes carry the load; 5% either side of that.
    EXPECT_GT(ratio, 1.0);
    EXPECT_LT(ratio, 1.3);
  }
}

// The n = 10 elastic grain squeezed triaxially to eps 0.15 in 12 steps, cap off, with a fixed
// contact radius or one that follows the stretch from `onset` on (the two tests below).
PlateRunOptions ConfinedTriaxial(bool follows, double onset) {
  auto o = Options("triaxial", 0.15, 12);
  o.pressure_cap_Pa = 1e15;
  o.contact_radius_follows_stretch = follows;
  o.contact_radius_stretch_onset = onset;
  return o;
}

// A contact radius that follows the node's stretch (docs/design.md §3.4) moves the family of
// every node in contact: its force is the penalty energy's gradient, so the energy balance holds
// as with the fixed radius, and the confined triaxial grain, whose half-spacing of material under
// the plates is no longer rigid, carries less force at the same plate travel.
TEST(PlateConfinement, ContactRadiusFollowingTheStretchKeepsTheEnergyBalance) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);
  const auto a = RunPlateConfinement(g, Material(), ConfinedTriaxial(false, 1.0));
  const auto b = RunPlateConfinement(g, Material(), ConfinedTriaxial(true, 1.0));
  ASSERT_EQ(LastValid(b), b.steps - 1);
  EXPECT_EQ(b.unconverged_steps, 0);
  const int k = b.steps - 1;
  std::printf("[ contact radius follows stretch ] eps %.3f force %.1f N (fixed radius %.1f N), energy balance error "
              "%.2e (fixed %.2e)\n",
              b.strain[k], b.plate_force_N[k * kPlates], a.plate_force_N[k * kPlates], b.energy_balance_error,
              a.energy_balance_error);
  EXPECT_LT(std::abs(b.energy_balance_error), 0.01);
  EXPECT_LT(b.contact_energy_J[k], 0.01 * b.strain_energy_J[k]);
  EXPECT_LT(b.plate_force_N[k * kPlates], 0.9 * a.plate_force_N[k * kPlates]);
}

// With an onset (rho_i = r_c min(1, lambda_i / onset)) the radius stays r_c at the first contact:
// the n = 10 Hertz ratio is that of the fixed radius to eps 0.03 (data/pd/README.md), and the
// confined grain still carries less force than with the fixed radius, with the same energy balance.
TEST(PlateConfinement, ContactRadiusOnsetLeavesTheFirstContactAlone) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);
  auto fixed = Options("uniaxial", 0.04, 8), onset = fixed;
  fixed.contact_radius_follows_stretch = false;
  onset.contact_radius_follows_stretch = true;
  onset.contact_radius_stretch_onset = 0.97;
  const auto a = RunPlateConfinement(g, Material(), fixed);
  const auto b = RunPlateConfinement(g, Material(), onset);
  for (int k = 3; k < b.steps; ++k) {
    const double eps = b.strain[k], ratio = HertzRatio(g, b, k);
    std::printf("[ hertz n=10 onset 0.97 ] eps %.3f  F_pd/F_hertz %.3f\n", eps, ratio);
    EXPECT_GT(ratio, 1.0);
    EXPECT_LT(ratio, 1.3);
    if (eps < 0.0301) {
      EXPECT_NEAR(b.plate_force_N[k * kPlates], a.plate_force_N[k * kPlates], 1e-3 * a.plate_force_N[k * kPlates]);
    }
  }
  const auto c = RunPlateConfinement(g, Material(), ConfinedTriaxial(false, 0.97));
  const auto d = RunPlateConfinement(g, Material(), ConfinedTriaxial(true, 0.97));
  ASSERT_EQ(LastValid(d), d.steps - 1);
  EXPECT_EQ(d.unconverged_steps, 0);
  const int k = d.steps - 1;
  std::printf("[ contact radius onset 0.97 ] eps %.3f force %.1f N (fixed radius %.1f N), energy balance error %.2e\n",
              d.strain[k], d.plate_force_N[k * kPlates], c.plate_force_N[k * kPlates], d.energy_balance_error);
  EXPECT_LT(std::abs(d.energy_balance_error), 0.01);
  EXPECT_LT(d.plate_force_N[k * kPlates], 0.95 * c.plate_force_N[k * kPlates]);
}

TEST(PlateConfinement, CollapseEndsTheCaseAtTheLastValidStep) {
  // Without the finite dilatation and the stabilisation, an elastic grain squeezed triaxially
  // far beyond eps 0.17 collapses (docs/design.md §3.5); detection ends the case there.
  const Grain g = SmallGrain(NodeSet::kShells, 8);
  auto o = Options("triaxial", 0.6, 12);
  o.max_iterations = 4000;
  o.pressure_cap_Pa = 1e15;
  LpsMaterial m = Material();
  m.dilatation = Dilatation::kLinear;
  m.stabilization = 0.0;
  const auto r = RunPlateConfinement(g, m, o);
  ASSERT_TRUE(r.collapsed_at_strain.has_value());
  // The collapsed step is the last one recorded, invalid, and shows the failure that ended it.
  const int k = r.steps - 1;
  EXPECT_FALSE(r.valid[k]);
  EXPECT_TRUE(r.min_bond_ratio[k] < 0.3 || !r.converged[k]) << r.min_bond_ratio[k];
  // collapsed_at_strain is exactly the strain of the last valid step before it.
  const int last_valid = LastValid(r);
  ASSERT_GE(last_valid, 0);
  EXPECT_LT(last_valid, k);
  EXPECT_EQ(*r.collapsed_at_strain, r.strain[last_valid]);
}

// Uniform compression of the free grain against the closed form of the finite dilatation: every
// node has theta = 3 (lambda - 1) exactly and W = k theta^2 / 2 per reference volume, so with
// V = lambda^3 V0, p = -dW/dV = -k theta / lambda^2.
TEST(PlateConfinement, UniformCompressionPressureMatchesTheBulkModulus) {
  const Grain g = SmallGrain(NodeSet::kShells, 12);
  LpsMaterial m = Material();
  m.repulsion = false;
  for (const double ratio : {0.95, 0.85}) {
    const double lambda = std::cbrt(ratio), theta = 3.0 * (lambda - 1.0);
    const double closed = -m.bulk_modulus_Pa * theta / (lambda * lambda);
    const double p = UniformCompressionPressure(g, m, ratio);
    std::printf("[ uniform V/V0 %.2f ] p %.4f GPa, closed form %.4f GPa\n", ratio, p * 1e-9, closed * 1e-9);
    EXPECT_NEAR(p, closed, 0.05 * closed);
  }
  // A porous grain is softer once its pores crush, and solid again once they are closed.
  LpsMaterial porous = m;
  porous.crush_pressure_Pa = 100e6;
  porous.crush_hardening_Pa = 1e9;
  porous.porosity = 0.2;
  EXPECT_LT(UniformCompressionPressure(g, porous, 0.85), 0.5 * UniformCompressionPressure(g, m, 0.85));
}

TEST(PlateConfinement, TriaxialPlasticGrainEndsAtThePressureCapWithoutCollapse) {
  const Grain g = SmallGrain(NodeSet::kShells, 12);
  const auto o = Options("triaxial", 0.3, 40);
  const auto r = RunPlateConfinement(g, Material(190e6), o);
  ASSERT_TRUE(r.pressure_cap_at_strain.has_value());
  EXPECT_FALSE(r.collapsed_at_strain.has_value());
  EXPECT_EQ(r.unconverged_steps, 0);
  EXPECT_GE(r.mean_pressure_Pa.back(), o.pressure_cap_Pa);
  EXPECT_LT(r.mean_pressure_Pa[r.steps - 2], o.pressure_cap_Pa);
  EXPECT_DOUBLE_EQ(*r.pressure_cap_at_strain, r.strain.back());
  EXPECT_GT(*r.pressure_cap_at_strain, 0.12);
  EXPECT_LT(std::abs(r.energy_balance_error), 0.01);
}

TEST(PlateConfinement, UnloadingRecordsTheBranchAndTheResidualStrain) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);
  for (const double yield : {0.0, 190e6}) {
    auto o = Options("uniaxial", 0.12, 12);
    o.unload = true;
    const auto r = RunPlateConfinement(g, Material(yield), o);
    ASSERT_TRUE(r.unloaded) << yield;
    int loading = 0;
    for (int ph : r.phase) loading += ph == 0 ? 1 : 0;
    ASSERT_EQ(loading, 12);
    ASSERT_GT(r.steps, 12);
    for (int k = 12; k < r.steps; ++k) {
      EXPECT_EQ(r.phase[k], 1);
      EXPECT_LE(r.plate_force_N[k * kPlates], r.plate_force_N[(k - 1) * kPlates] + 1e-9) << "unloading force must fall";
    }
    EXPECT_NEAR(r.plate_force_N[(r.steps - 1) * kPlates], 0.0, 1e-6 * r.max_force_N);
    for (int a = 0; a < kPlates; ++a)
      if (a == 0 || a == 6) {
        EXPECT_FALSE(std::isnan(r.residual_strain[a]));
      } else {
        EXPECT_TRUE(std::isnan(r.residual_strain[a]));
      }
    std::printf("[ unload yield %.0f MPa ] residual strain %.4f, dissipation %.3e J of work %.3e J\n", yield * 1e-6,
                r.residual_strain[0], r.plastic_dissipation_J.back(), r.external_work_J.back());
    if (yield == 0.0) {
      // Elastic: back to first contact within one load step, nothing dissipated.
      EXPECT_LT(r.residual_strain[0], 0.12 / 12);
      EXPECT_EQ(r.plastic_dissipation_J.back(), 0.0);
    } else {
      // Plastic: a permanent flattening, and the work that did not come back was dissipated.
      EXPECT_GT(r.residual_strain[0], 0.02);
      // Some work came back on unloading; most of the net work was dissipated.
      EXPECT_LT(r.external_work_J.back(), r.external_work_J[11]);
      EXPECT_GT(r.plastic_dissipation_J.back(), 0.5 * r.external_work_J.back());
      EXPECT_LT(std::abs(r.energy_balance_error), 0.02);
    }
  }
}

TEST(PlateConfinement, PorousGrainIsSofterAndKeepsMoreResidualStrain) {
  const Grain g = SmallGrain(NodeSet::kShells, 10);
  auto o = Options("triaxial", 0.12, 12);
  o.unload = true;
  LpsMaterial porous = Material(190e6);
  porous.crush_pressure_Pa = 100e6;
  porous.crush_hardening_Pa = 1e9;
  porous.porosity = 0.2;
  const auto solid = RunPlateConfinement(g, Material(190e6), o);
  const auto crushed = RunPlateConfinement(g, porous, o);
  ASSERT_TRUE(solid.unloaded);
  ASSERT_TRUE(crushed.unloaded);
  EXPECT_LT(crushed.plate_force_N[11 * kPlates], 0.8 * solid.plate_force_N[11 * kPlates]);
  EXPECT_GT(crushed.residual_strain[0], solid.residual_strain[0] + 0.01);
  std::printf("[ porous ] force at eps 0.12 %.1f N (solid %.1f N); residual strain %.4f (solid %.4f)\n",
              crushed.plate_force_N[11 * kPlates], solid.plate_force_N[11 * kPlates], crushed.residual_strain[0],
              solid.residual_strain[0]);
}

TEST(PlateConfinement, BadUnloadAndGeometryAreRejected) {
  auto o = Options("[1, null, null, null, null, null, null, null, null, null, null, null]", 0.1, 4);
  EXPECT_FALSE(o.Validate().has_value());
  o.unload = true;
  ASSERT_TRUE(o.Validate().has_value());
  EXPECT_NE(o.Validate()->find("no present plate opposes it"), std::string::npos) << *o.Validate();
  auto fast = Options("[2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2]", 0.5, 4);
  ASSERT_TRUE(fast.Validate().has_value());
  EXPECT_NE(fast.Validate()->find("max_strain x rate < 0.9"), std::string::npos) << *fast.Validate();
}

}  // namespace
}  // namespace mpdem::calibrate::pd
