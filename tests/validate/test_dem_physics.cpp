// DEM contact physics beyond the law's loading forces (dem.h): the contact memory on its
// unloading and reloading branches at non-zero force (grain-wall and grain-grain), the Coulomb
// limit |F_t| <= mu F_n of the tangential spring, and the energy balance of a die compaction
// (ram work = stored energy + kinetic energy + dissipation).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "dem/contact_model.h"
#include "mpdem/calibrate/multipoint_law.h"
#include "mpdem/validate/dem.h"

namespace mpdem::validate::dem {
namespace {

constexpr double kR = 5e-4;

law::Grain GrainOf(const Options& o) {
  return law::Grain::FromElastic(kR, o.youngs_modulus_Pa, o.poisson_ratio);
}

Walls NoWalls() {
  Walls w;
  w.cylinder = w.bottom = w.ram = false;
  return w;
}

// The contact memory of dem.h: the law sees eps itself at or above the largest strain, else
// eps_eff = max(eps_max - S (eps_max - eps), eps - eps_max (1 - 1/S)). The memory holds eps_max
// rounded down to float (contact_model.h), so the closed form uses that number.
double EffectiveStrain(double eps, double eps_max, double s) {
  const double e_max = detail::FloatBelow(eps_max);
  if (eps >= e_max) return eps;
  return std::max(e_max - s * (e_max - eps), eps - e_max * (1.0 - 1.0 / s));
}

// A contact loaded to 0.1, unloaded part-way (0.098, 0.095: on the stiff branch, force well
// above zero for S = 10), reloaded to its largest strain (the loaded force again) and beyond
// (the virgin curve, new memory), unloaded from there, then separated (eps below
// eps_max (1 - 1/S): no force). S = 1 switches the memory off (virgin curve throughout).
const double kPath[] = {0.1, 0.098, 0.095, 0.1, 0.11, 0.108, 0.0985};

// One grain between the bottom punch (strain 0) and the ram (strain along kPath): the ram force
// is the law's plate force at the ram's effective strain.
TEST(DemContactMemory, WallContactUnloadsAndReloadsAlongTheStiffPath) {
  for (const double s : {1.0, 10.0}) {
    Options o;
    o.unloading_stiffness_ratio = s;
    Walls w = NoWalls();
    w.bottom = w.ram = true;
    w.bottom_z_m = -kR;
    w.ram_z_m = kR * (1.0 - kPath[0]);  // the system sees its walls from the start
    System system(o, LawSetup{}, w, {0.0}, {0.0}, {0.0}, {kR});
    double eps_max = 0.0, loaded = 0.0;
    int nonzero_unloading = 0;
    for (const double target : kPath) {
      system.walls().ram_z_m = kR * (1.0 - target);
      system.ComputeForces(1);
      const double eps = (kR - system.walls().ram_z_m) / kR;  // as the kernel forms it
      const double eps_eff = EffectiveStrain(eps, eps_max, s);
      eps_max = std::max(eps_max, eps);
      const double strains[2] = {0.0, eps_eff};
      double f[2];
      law::PlateForces(LawSetup{}.parameters, law::Variant::kSeed, GrainOf(o), true, strains, 2, f);
      const double got = system.loads().ram_force_N;
      if (target == kPath[0]) loaded = got;
      EXPECT_NEAR(got, f[1], 1e-9 * loaded) << "S = " << s << ", strain " << target;
      if (s > 1 && eps < detail::FloatBelow(eps_max) && eps_eff > 0) {
        // The stiff branch: below the virgin force at the same strain, above zero.
        double virgin[2];
        const double at[2] = {0.0, eps};
        law::PlateForces(LawSetup{}.parameters, law::Variant::kSeed, GrainOf(o), true, at, 2, virgin);
        EXPECT_LT(got, 0.9 * virgin[1]) << "strain " << target;
        EXPECT_GT(got, 0.05 * loaded) << "strain " << target;
        ++nonzero_unloading;
      }
    }
    if (s > 1) {
      EXPECT_EQ(nonzero_unloading, 3);  // 0.098, 0.095 and 0.108
      EXPECT_EQ(system.loads().ram_force_N, 0.0);  // separated at 0.0985 < 0.11 * 0.9
    }
  }
}

// Two grains in contact (no walls), grain B moved along z to prescribe the pair strain
// eps = (2R - d) / 2R along kPath: the force on B is the single-contact law at eps_eff plus
// Hertz at eps_eff, both grains seeing the same pair memory.
TEST(DemContactMemory, GrainContactUnloadsAndReloadsAlongTheStiffPath) {
  for (const double s : {1.0, 10.0}) {
    Options o;
    o.unloading_stiffness_ratio = s;
    System system(o, LawSetup{}, NoWalls(), {0.0, 0.0}, {0.0, 0.0}, {0.0, 2.0 * kR}, {kR, kR});
    double eps_max = 0.0, loaded = 0.0;
    int nonzero_unloading = 0;
    for (const double target : kPath) {
      system.SetPosition(1, 0.0, 0.0, 2.0 * kR * (1.0 - target));
      system.ComputeForces(1);
      const double d = system.z()[1] - system.z()[0];
      const double eps = (2.0 * kR - d) / (2.0 * kR);
      const double eps_eff = EffectiveStrain(eps, eps_max, s);
      eps_max = std::max(eps_max, eps);
      double f = 0.0;
      if (eps_eff > 0) law::PlateForces(LawSetup{}.parameters, law::Variant::kSeed, GrainOf(o), true, &eps_eff, 1, &f);
      const double got = system.fz()[1];
      if (target == kPath[0]) loaded = got;
      EXPECT_NEAR(got, f, 1e-9 * loaded) << "S = " << s << ", strain " << target;
      EXPECT_EQ(system.fz()[0], -got);
      EXPECT_EQ(system.fx()[1], 0.0);
      if (s > 1 && eps < detail::FloatBelow(eps_max) && eps_eff > 0) {
        double virgin = 0.0;
        law::PlateForces(LawSetup{}.parameters, law::Variant::kSeed, GrainOf(o), true, &eps, 1, &virgin);
        EXPECT_LT(got, 0.9 * virgin) << "strain " << target;
        EXPECT_GT(got, 0.05 * loaded) << "strain " << target;
        ++nonzero_unloading;
      }
    }
    EXPECT_GT(loaded, 0.0);
    if (s > 1) {
      EXPECT_EQ(nonzero_unloading, 3);
      EXPECT_EQ(system.fz()[1], 0.0);
    }
  }
}

// Coulomb friction at the punches: a grain squeezed between bottom and ram (equal strains, so
// no vertical motion and no spin) slides along x. Each wall's tangential force is bounded by
// mu_wall times its normal force and reaches the bound once the spring saturates; the
// friction opposes the motion and brakes the grain.
TEST(DemCoulomb, WallFrictionStaysWithinMuTimesTheNormalForce) {
  Options o;
  Walls w = NoWalls();
  w.bottom = w.ram = true;
  const double eps = 0.08;
  w.bottom_z_m = -kR * (1.0 - eps);
  w.ram_z_m = kR * (1.0 - eps);
  System system(o, LawSetup{}, w, {0.0}, {0.0}, {0.0}, {kR});
  const double v0 = 3.0;
  system.SetVelocity(0, v0, 0.0, 0.0);
  system.ComputeForces(1);
  const double f_n = system.loads().ram_force_N;
  ASSERT_GT(f_n, 0.0);
  double largest = 0.0;
  int saturated = 0;
  for (int step = 0; step < 400 && system.vx()[0] > 0; ++step) {
    const double v_before = system.vx()[0], dt = system.dt_s();
    system.Step(1);
    // The walls are planes: horizontal motion leaves the normal forces as they were.
    EXPECT_NEAR(system.loads().ram_force_N, f_n, 1e-12 * f_n);
    EXPECT_EQ(system.fz()[0], 0.0);
    const double f_t = system.fx()[0];  // both walls' tangential forces
    const double ratio = std::abs(f_t) / (2.0 * o.friction_wall * f_n);
    EXPECT_LE(ratio, 1.0 + 1e-12) << "step " << step;
    EXPECT_LT(f_t, 0.0) << "step " << step;  // against the motion
    // Symplectic Euler: the velocity changes by F dt / m.
    EXPECT_NEAR(system.vx()[0], v_before + f_t * dt / system.Mass(0), 1e-12 * v0);
    largest = std::max(largest, ratio);
    saturated += ratio > 1.0 - 1e-12;
  }
  EXPECT_GT(saturated, 5);
  EXPECT_GE(largest, 1.0 - 1e-12);
  EXPECT_LT(system.vx()[0], v0);
}

// Coulomb friction between grains: A on the bottom punch carries B under the ram (frictionless
// punches, no normal damping, so the pair's normal force is its elastic force, the Coulomb
// bound of the kernel). A and B move apart along x; at every step in contact the pair force on B,
// split along the normal n = (x_B - x_A)/|x_B - x_A| of the positions the forces were
// evaluated at, has |F_t| <= mu_grain F_n, with equality once the contact slides.
TEST(DemCoulomb, GrainFrictionStaysWithinMuTimesTheNormalForce) {
  Options o;
  o.friction_wall = 0.0;
  o.normal_damping_ratio = 0.0;
  Walls w = NoWalls();
  w.bottom = w.ram = true;
  const double e_wall = 0.03, e_pair = 0.05;
  const double z_a = kR * (1.0 - e_wall), z_b = z_a + 2.0 * kR * (1.0 - e_pair);
  w.bottom_z_m = 0.0;
  w.ram_z_m = z_b + kR * (1.0 - e_wall);
  System system(o, LawSetup{}, w, {0.0, 0.0}, {0.0, 0.0}, {z_a, z_b}, {kR, kR});
  system.SetVelocity(0, -0.5, 0.0, 0.0);
  system.SetVelocity(1, 0.5, 0.0, 0.0);
  system.ComputeForces(1);
  double largest = 0.0;
  int saturated = 0, in_contact = 0;
  for (int step = 0; step < 80; ++step) {
    const std::vector<double> x = system.x(), y = system.y(), z = system.z();
    system.Step(1);
    double n[3] = {x[1] - x[0], y[1] - y[0], z[1] - z[0]};
    const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (double& c : n) c /= len;
    // B touches only A and the ram, whose force on B is -F_ram along z.
    const double pair[3] = {system.fx()[1], system.fy()[1], system.fz()[1] + system.loads().ram_force_N};
    const double f_n = pair[0] * n[0] + pair[1] * n[1] + pair[2] * n[2];
    if (!(f_n > 0.0)) break;  // undamped, the pair bounces apart after a while
    ++in_contact;
    double t2 = 0.0;
    for (int c = 0; c < 3; ++c) t2 += (pair[c] - f_n * n[c]) * (pair[c] - f_n * n[c]);
    const double ratio = std::sqrt(t2) / (o.friction_grain * f_n);
    EXPECT_LE(ratio, 1.0 + 1e-9) << "step " << step;
    largest = std::max(largest, ratio);
    saturated += ratio > 1.0 - 1e-9;
  }
  EXPECT_GT(in_contact, 40);
  EXPECT_GT(saturated, 5);
  EXPECT_GE(largest, 1.0 - 1e-9);
}

// Stored energy of the contacts (J) for the variational law without contact memory: the
// multipoint grain energies E_i = A k R^3 tau^(m+1)/((m+1)(p+1)) over all of a grain's listed
// contacts (multipoint_law.h: F_j = dE_i/du_j), plus Hertz, whose energy is HertzEnergy per
// grain side: twice for a pair (overlap 2R eps), once for a wall (overlap R eps). Equal radii.
double StoredEnergy(const System& system) {
  const LawSetup& law = system.law();
  const Walls& w = system.walls();
  const law::Grain g = GrainOf(system.options());
  const std::vector<double> x = system.x(), y = system.y(), z = system.z();
  const int n = system.size();
  std::vector<std::vector<double>> strains(n);
  double hertz = 0.0;
  for (const auto& [i, j] : system.ListedPairs()) {
    const double dx = x[j] - x[i], dy = y[j] - y[i], dz = z[j] - z[i];
    const double eps = (2.0 * kR - std::sqrt(dx * dx + dy * dy + dz * dz)) / (2.0 * kR);
    strains[i].push_back(eps);
    strains[j].push_back(eps);
    hertz += 2.0 * law::HertzEnergy(law.parameters.hertz_scale, g, eps);
  }
  double multipoint = 0.0;
  for (int i = 0; i < n; ++i) {
    const double walls[3] = {(kR - (w.cylinder_radius_m - std::hypot(x[i], y[i]))) / kR,
                             (kR - (z[i] - w.bottom_z_m)) / kR, (kR - (w.ram_z_m - z[i])) / kR};
    for (double e : walls) {
      strains[i].push_back(e);
      hertz += law::HertzEnergy(law.parameters.hertz_scale, g, e);
    }
    multipoint += law::GrainEnergy(law.parameters, g, strains[i].data(), static_cast<int>(strains[i].size()));
  }
  return multipoint + hertz;
}

struct Balance {
  double ram_work_J = 0.0, stored_J = 0.0, kinetic_J = 0.0, axial_force_N = 0.0;
};

// 80 equal grains compacted by the ram at constant speed until it has moved 25% of the
// column (ram work = integral of F_ram dz, left point of each step as the kernel moves the ram).
Balance Compact(Options o) {
  const int grains = 80;
  const double die = 5.0 * kR;
  const Packing p = RandomLoosePacking(grains, kR, 0.0, die, 0.5, 3);
  Walls w;
  w.cylinder_radius_m = die;
  w.bottom_z_m = 0.0;
  w.ram_z_m = p.height_m;
  w.ram_velocity_m_per_s = -0.5;
  LawSetup law;
  law.variant = law::Variant::kVariational;
  System system(o, law, w, p.x_m, p.y_m, p.z_m, p.radius_m);
  system.ComputeForces(1);
  Balance b;
  const double u0 = StoredEnergy(system), k0 = system.Measure().kinetic_energy_J;
  const double stop = p.height_m * 0.75;
  while (system.walls().ram_z_m > stop) {
    const double dt = system.dt_s();
    system.Step(1);
    b.ram_work_J += system.loads().ram_force_N * (-system.walls().ram_velocity_m_per_s) * dt;
    b.axial_force_N = system.loads().ram_force_N;
  }
  b.stored_J = StoredEnergy(system) - u0;
  b.kinetic_J = system.Measure().kinetic_energy_J - k0;
  return b;
}

// Without any dissipation (no friction, no damping, no contact memory) the ram's work is the
// stored contact energy plus the kinetic energy, to the time integration's error, which halves
// with the time step (symplectic Euler: first order). With the default Coulomb friction and
// normal damping on, the difference is the dissipated energy: positive, and well above that
// error. (The contact memory stays off: with it the law's force has no energy to compare with.)
TEST(DemEnergy, RamWorkIsStoredPlusKineticPlusDissipated) {
  Options o;
  o.friction_grain = o.friction_wall = 0.0;
  o.normal_damping_ratio = 0.0;
  o.unloading_stiffness_ratio = 1.0;
  double error[2];
  for (int k = 0; k < 2; ++k) {
    o.time_step_safety = k == 0 ? 0.4 : 0.2;
    const Balance b = Compact(o);
    ASSERT_GT(b.axial_force_N, 0.0);
    ASSERT_GT(b.stored_J, 0.0);
    error[k] = (b.ram_work_J - b.stored_J - b.kinetic_J) / b.ram_work_J;
    std::printf("time_step_safety %.1f: ram work %.6e J, stored %.6e J, kinetic %.3e J, error %.2e\n",
                o.time_step_safety, b.ram_work_J, b.stored_J, b.kinetic_J, error[k]);
    EXPECT_LT(std::abs(error[k]), 0.005) << "time_step_safety " << o.time_step_safety;
  }
  EXPECT_LT(std::abs(error[1]), 0.75 * std::abs(error[0]));
  Options dissipative;
  dissipative.unloading_stiffness_ratio = 1.0;
  const Balance d = Compact(dissipative);
  const double dissipated = d.ram_work_J - d.stored_J - d.kinetic_J;
  std::printf("friction and damping: ram work %.6e J, stored %.6e J, dissipated %.6e J\n", d.ram_work_J,
              d.stored_J, dissipated);
  EXPECT_GT(dissipated, 0.05 * d.ram_work_J);
}

}  // namespace
}  // namespace mpdem::validate::dem
