// Pass 2, pair by pair (see pair_forces.h). Model: dem.h (law, Hertz, damping, friction).
#include "pair_forces.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "contact_model.h"
#include "cpu_simd.h"
#include "mpdem/calibrate/multipoint_law.h"
#include "mpdem/engine/error.h"

namespace mpdem::validate::dem::detail {
namespace {

template <bool kCoulomb>
__attribute__((always_inline)) inline void PairLoop(const PairConstants& k, const PairGrains& g,
                                                    const std::uint32_t* lower,
                                                    const std::uint32_t* upper, std::uint32_t begin,
                                                    std::uint32_t end, const PairSlots& s) {
  const double beta = k.beta, floor = k.eta_floor, n_exp = k.stiffness_exponent;
  const double s_unload = k.unloading_stiffness_ratio, dt = k.dt_s, mu = k.friction;
  const double two_zeta_n = 2.0 * k.normal_damping_ratio, two_zeta_t = 2.0 * k.drag_damping_ratio;
  const double tangential_ratio = k.tangential_ratio, hertz_scale = k.hertz_scale;
  const double youngs = k.youngs_modulus_Pa, poisson = k.poisson_ratio;
  // Local copies: loads through pointers inside conditional code would block vectorisation.
  const double *position = g.position, *motion = g.motion, *theta = g.theta;
  double* slot = s.slot;
  float *torque_x = s.torque_x, *torque_y = s.torque_y, *torque_z = s.torque_z;
  float *spring_x = s.spring_x, *spring_y = s.spring_y, *spring_z = s.spring_z;
  const std::int64_t count = static_cast<std::int64_t>(end) - begin;
  const std::uint32_t* upper_here = upper + begin;
  double* out = slot + 4 * static_cast<std::int64_t>(begin);
  float *tx_here = torque_x + begin, *ty_here = torque_y + begin, *tz_here = torque_z + begin;
  float *sx_here = spring_x + begin, *sy_here = spring_y + begin, *sz_here = spring_z + begin;
#pragma omp simd
  for (std::int64_t p = 0; p < count; ++p) {
    // Indices, not record pointers: GCC vectorises indexed loads (gathers), not pointer ones.
    const std::int64_t a = lower[p], c = upper_here[p];
    const double eps_eff = out[4 * p + 0], eps = out[4 * p + 3];
    const double theta_a = theta[a], theta_c = theta[c];
    // Neither grain sees this contact (eta <= 0 on both sides, no overlap): no force.
    const bool seen = !((eps_eff <= 0.0) & (eps_eff + beta * std::max(theta_a, theta_c) <= 0.0));
    // F_ji of pass 1 from both sides (the same eps_eff: strain and memory are symmetric).
    const double f_multi = 0.5 * (out[4 * p + 1] + out[4 * p + 2]);
    const double ra = position[4 * a + kRadius], rc = position[4 * c + kRadius], length = ra + rc;
    const law::Grain grain_a{ra, 0.0, youngs, poisson};
    const law::Grain grain_c{rc, 0.0, youngs, poisson};
    const double hertz_a = law::HertzForce(hertz_scale, grain_a, eps_eff);
    const double hertz_c = law::HertzForce(hertz_scale, grain_c, eps_eff);
    // The mean of the two grains' Hertz terms (the same number for equal radii).
    const double f_hertz = rc != ra ? 0.5 * (hertz_a + hertz_c) : hertz_a;
    const double f_elastic = f_multi + f_hertz;
    const double dx = position[4 * c + kX] - position[4 * a + kX], dy = position[4 * c + kY] - position[4 * a + kY], dz = position[4 * c + kZ] - position[4 * a + kZ];
    const double dist = std::sqrt(dx * dx + dy * dy + dz * dz);
    const bool active = seen & (f_elastic > 0.0) & (dist > 0.0);
    const double inv_dist = 1.0 / dist;
    const double nx = inv_dist * dx, ny = inv_dist * dy, nz = inv_dist * dz;  // from a to c
    // Normal stiffness with eta the mean of both grains' eta.
    const double eta = 0.5 * (law::Eta(eps_eff, beta, theta_a) + law::Eta(eps_eff, beta, theta_c));
    const double k_n =
        NormalStiffness(f_multi, f_hertz, eta, eps_eff, eps, length, floor, n_exp, s_unload);
    // sqrt(m_eff k_n), m_eff = 1 / (1/m_a + 1/m_c): the damping scale.
    const double root_mk = std::sqrt(k_n / (motion[8 * a + kInvMass] + motion[8 * c + kInvMass]));
    // Velocity of c relative to a at the contact point: v_c - w_c x (r_c n) - v_a - w_a x (r_a n).
    const double wax = motion[8 * a + kWx], way = motion[8 * a + kWy], waz = motion[8 * a + kWz];
    const double wcx = motion[8 * c + kWx], wcy = motion[8 * c + kWy], wcz = motion[8 * c + kWz];
    const double vrx = (motion[8 * c + kVx] - rc * (wcy * nz - wcz * ny)) - (motion[8 * a + kVx] + ra * (way * nz - waz * ny));
    const double vry = (motion[8 * c + kVy] - rc * (wcz * nx - wcx * nz)) - (motion[8 * a + kVy] + ra * (waz * nx - wax * nz));
    const double vrz = (motion[8 * c + kVz] - rc * (wcx * ny - wcy * nx)) - (motion[8 * a + kVz] + ra * (wax * ny - way * nx));
    const double v_n = vrx * nx + vry * ny + vrz * nz;
    const double f_normal = std::max(0.0, f_elastic - two_zeta_n * root_mk * v_n);
    const double vtx = vrx - v_n * nx, vty = vry - v_n * ny, vtz = vrz - v_n * nz;
    double ftx, fty, ftz, k_t;
    if constexpr (kCoulomb) {
      k_t = tangential_ratio * k_n;
      double ux, uy, uz;
      TangentialSpring(sx_here[p], sy_here[p], sz_here[p], nx, ny, nz, vtx, vty, vtz, dt, k_t,
                       mu * f_elastic, ftx, fty, ftz, ux, uy, uz);
      sx_here[p] = active ? static_cast<float>(ux) : 0.0f;
      sy_here[p] = active ? static_cast<float>(uy) : 0.0f;
      sz_here[p] = active ? static_cast<float>(uz) : 0.0f;
    } else {
      k_t = 0.0;
      const double c_t = two_zeta_t * root_mk;
      ftx = c_t * vtx;
      fty = c_t * vty;
      ftz = c_t * vtz;
      sx_here[p] = sy_here[p] = sz_here[p] = 0.0f;
    }
    // Force on a (c gets the opposite), and the torque arm n x F of both grains.
    const double fax = ftx - f_normal * nx, fay = fty - f_normal * ny, faz = ftz - f_normal * nz;
    out[4 * p + 0] = active ? fax : 0.0;
    out[4 * p + 1] = active ? fay : 0.0;
    out[4 * p + 2] = active ? faz : 0.0;
    out[4 * p + 3] = active ? k_n + k_t : 0.0;
    tx_here[p] = active ? static_cast<float>(ny * faz - nz * fay) : 0.0f;
    ty_here[p] = active ? static_cast<float>(nz * fax - nx * faz) : 0.0f;
    tz_here[p] = active ? static_cast<float>(nx * fay - ny * fax) : 0.0f;
  }
}

__attribute__((always_inline)) inline double StrainLoop(const PairGrains& g, double s_unload,
                                                        const std::uint32_t* lower,
                                                        const std::uint32_t* upper,
                                                        std::uint32_t begin, std::uint32_t end,
                                                        float* strain_max, double* slot) {
  const double* position = g.position;
  const std::int64_t count = static_cast<std::int64_t>(end) - begin;
  const std::uint32_t* upper_here = upper + begin;
  float* max_here = strain_max + begin;
  double* out = slot + 4 * static_cast<std::int64_t>(begin);
  const double permanent = 1.0 - 1.0 / s_unload;
  double largest = -std::numeric_limits<double>::infinity();
#pragma omp simd reduction(max : largest)
  for (std::int64_t p = 0; p < count; ++p) {
    // Indices, not record pointers: GCC vectorises indexed loads (gathers), not pointer ones.
    const std::int64_t a = lower[p], c = upper_here[p];
    const double dx = position[4 * c + kX] - position[4 * a + kX], dy = position[4 * c + kY] - position[4 * a + kY], dz = position[4 * c + kZ] - position[4 * a + kZ];
    const double length = position[4 * a + kRadius] + position[4 * c + kRadius];
    const double eps = (length - std::sqrt(dx * dx + dy * dy + dz * dz)) / length;
    largest = std::max(largest, eps);
    const float updated = UpdatedStrainMax(eps, max_here[p]);
    max_here[p] = updated;
    out[4 * p + 0] = EffectiveStrain(eps, updated, s_unload, permanent);
    out[4 * p + 3] = eps;
  }
  return largest;
}

#define MPDEM_PAIR_FORCES_BODY                                          \
  if (constants.coulomb)                                                \
    PairLoop<true>(constants, grains, lower, upper, begin, end, slots); \
  else                                                                  \
    PairLoop<false>(constants, grains, lower, upper, begin, end, slots);

#define MPDEM_PAIR_STRAINS_BODY \
  return StrainLoop(grains, unloading_stiffness_ratio, lower, upper, begin, end, strain_max, slot);

using PairStrainsFn = double (*)(const PairGrains&, double, const std::uint32_t*,
                                 const std::uint32_t*, std::uint32_t, std::uint32_t, float*,
                                 double*);

double PairStrainsBaseline(const PairGrains& grains, double unloading_stiffness_ratio,
                           const std::uint32_t* lower, const std::uint32_t* upper,
                           std::uint32_t begin, std::uint32_t end, float* strain_max,
                           double* slot) {
  MPDEM_PAIR_STRAINS_BODY
}

#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target("avx2"))) double PairStrainsAvx2(const PairGrains& grains,
                                                       double unloading_stiffness_ratio,
                                                       const std::uint32_t* lower,
                                                       const std::uint32_t* upper,
                                                       std::uint32_t begin, std::uint32_t end,
                                                       float* strain_max, double* slot) {
  MPDEM_PAIR_STRAINS_BODY
}
__attribute__((target("avx512f"))) double PairStrainsAvx512(
    const PairGrains& grains, double unloading_stiffness_ratio, const std::uint32_t* lower,
    const std::uint32_t* upper, std::uint32_t begin, std::uint32_t end, float* strain_max,
    double* slot){MPDEM_PAIR_STRAINS_BODY}
#endif

using PairForcesFn = void (*)(const PairConstants&, const PairGrains&, const std::uint32_t*,
                              const std::uint32_t*, std::uint32_t, std::uint32_t, const PairSlots&);

void PairForcesBaseline(const PairConstants& constants, const PairGrains& grains,
                        const std::uint32_t* lower, const std::uint32_t* upper, std::uint32_t begin,
                        std::uint32_t end, const PairSlots& slots) {
  MPDEM_PAIR_FORCES_BODY
}

#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target("avx2"))) void PairForcesAvx2(const PairConstants& constants,
                                                    const PairGrains& grains,
                                                    const std::uint32_t* lower,
                                                    const std::uint32_t* upper, std::uint32_t begin,
                                                    std::uint32_t end, const PairSlots& slots) {
  MPDEM_PAIR_FORCES_BODY
}
__attribute__((target("avx512f"))) void PairForcesAvx512(
    const PairConstants& constants, const PairGrains& grains, const std::uint32_t* lower,
    const std::uint32_t* upper, std::uint32_t begin, std::uint32_t end,
    const PairSlots& slots){MPDEM_PAIR_FORCES_BODY}
#endif

// Clones by variant: 0 baseline, 1 AVX2, 2 AVX-512 (the baseline stands in off x86-64).
#if defined(__x86_64__) && defined(__GNUC__)
#define MPDEM_PAIR_CLONES(name) {name##Baseline, name##Avx2, name##Avx512}
#else
#define MPDEM_PAIR_CLONES(name) {name##Baseline, name##Baseline, name##Baseline}
#endif
const PairStrainsFn kStrainsClones[3] = MPDEM_PAIR_CLONES(PairStrains);
const PairForcesFn kForcesClones[3] = MPDEM_PAIR_CLONES(PairForces);

const int kBestVariant = static_cast<int>(CpuSimdLevel());
const PairStrainsFn kPairStrains = kStrainsClones[kBestVariant];
const PairForcesFn kPairForces = kForcesClones[kBestVariant];

}  // namespace

int AvailablePairVariants() { return kBestVariant + 1; }

double PairStrainsVariant(int variant, const PairGrains& grains, double unloading_stiffness_ratio,
                          const std::uint32_t* lower, const std::uint32_t* upper,
                          std::uint32_t begin, std::uint32_t end, float* strain_max, double* slot) {
  MPDEM_ASSERT(variant >= 0 && variant < 3, "pair kernel variant out of range");
  return kStrainsClones[variant](grains, unloading_stiffness_ratio, lower, upper, begin, end,
                               strain_max, slot);
}

void PairForcesVariant(int variant, const PairConstants& constants, const PairGrains& grains,
                       const std::uint32_t* lower, const std::uint32_t* upper, std::uint32_t begin,
                       std::uint32_t end, const PairSlots& slots) {
  MPDEM_ASSERT(variant >= 0 && variant < 3, "pair kernel variant out of range");
  kForcesClones[variant](constants, grains, lower, upper, begin, end, slots);
}

double PairStrains(const PairGrains& grains, double unloading_stiffness_ratio,
                   const std::uint32_t* lower, const std::uint32_t* upper, std::uint32_t begin,
                   std::uint32_t end, float* strain_max, double* slot) {
  return kPairStrains(grains, unloading_stiffness_ratio, lower, upper, begin, end, strain_max,
                      slot);
}

void PairForces(const PairConstants& constants, const PairGrains& grains,
                const std::uint32_t* lower, const std::uint32_t* upper, std::uint32_t begin,
                std::uint32_t end, const PairSlots& slots) {
  kPairForces(constants, grains, lower, upper, begin, end, slots);
}

}  // namespace mpdem::validate::dem::detail
