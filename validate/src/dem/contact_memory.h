// The contact memory of the DEM kernel (dem.h: "unloading effects"), shared by every pass that
// forms an effective strain: the pair strains (pair_forces.cpp), pass 1's walls (kernel.cpp) and
// pass 3's walls (wall_forces.cpp). Branch-free, so that it vectorises in the SIMD clones.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>

namespace mpdem::validate::dem::detail {

// Float rounded down: the largest float <= v (v finite). Bit steps instead of nextafter so
// that loops vectorise; the same numbers as static_cast + nextafter towards -inf.
__attribute__((always_inline)) inline float FloatBelow(double v) {
  const float f = static_cast<float>(v);
  std::uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  // One float step towards -inf: |f| grows for f < 0, shrinks for f > 0; 0 -> -denorm_min.
  const std::uint32_t stepped = f > 0.0f ? bits - 1u : (f < 0.0f ? bits + 1u : 0x80000001u);
  float below;
  std::memcpy(&below, &stepped, sizeof below);
  return static_cast<double>(f) > v ? below : f;
}

// The stored largest strain after seeing `strain`: rounded down to float, so that on the
// loading branch strain >= eps_max and the virgin law is evaluated at exactly the current
// strain. A pure function (and idempotent), so both grains of a pair and the pair's owner get
// the same value.
__attribute__((always_inline)) inline float UpdatedStrainMax(double strain, float stored) {
  return strain > static_cast<double>(stored) ? FloatBelow(strain) : stored;
}

// The strain the law sees: the strain itself on the loading branch (strain >= eps_max), below
// it eps_eff = max(eps_max - S (eps_max - eps), eps - eps_max (1 - 1/S)); S is the unloading
// stiffness ratio and permanent = 1 - 1/S.
__attribute__((always_inline)) inline double EffectiveStrain(double strain, float strain_max,
                                                             double s, double permanent) {
  const double e_max = strain_max;
  const double below = std::max(e_max - s * (e_max - strain), strain - e_max * permanent);
  return strain >= e_max ? strain : below;
}

}  // namespace mpdem::validate::dem::detail
