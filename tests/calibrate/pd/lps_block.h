// Test helpers of the LPS closed forms: a cubic block of nodes with its interior (at least
// 2 delta from every face), the material, homogeneous deformations y = x + G x, and the
// peridynamic stress and von Mises stress at a node.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "mpdem/calibrate/pd/lps.h"

namespace mpdem::calibrate::pd::test_block {

inline constexpr double kE = 5e9, kNu = 0.4;
inline constexpr double kK = kE / (3 * (1 - 2 * kNu)), kMu = kE / (2 * (1 + kNu));
inline constexpr double kH = 1e-4;

struct Block {
  Grain grain;
  std::vector<int> interior;
};

inline Block MakeBlock(Influence influence, bool partial_volume, int side = 15) {
  std::vector<double> x, v;
  for (int k = 0; k < side; ++k)
    for (int j = 0; j < side; ++j)
      for (int i = 0; i < side; ++i) {
        x.insert(x.end(), {i * kH, j * kH, k * kH});
        v.push_back(kH * kH * kH);
      }
  Block b{BuildFamilies(x, v, kH, 3 * kH, influence, partial_volume), {}};
  const double lo = 6 * kH - 1e-12, hi = (side - 1 - 6) * kH + 1e-12;  // 2 delta inside
  for (int n = 0; n < b.grain.nodes; ++n) {
    bool in = true;
    for (int c = 0; c < 3; ++c) in = in && b.grain.position_m[3 * n + c] >= lo && b.grain.position_m[3 * n + c] <= hi;
    if (in) b.interior.push_back(n);
  }
  return b;
}

inline LpsMaterial Material(double yield = 0.0) {
  LpsMaterial m;
  m.bulk_modulus_Pa = kK;
  m.shear_modulus_Pa = kMu;
  m.yield_stress_Pa = yield;
  m.repulsion = false;
  return m;
}

// y = x + G x for a constant displacement gradient G (row-major 3x3).
inline std::vector<double> Deform(const Grain& g, const std::array<double, 9>& grad) {
  std::vector<double> y(g.position_m);
  for (int n = 0; n < g.nodes; ++n)
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) y[3 * n + r] += grad[3 * r + c] * g.position_m[3 * n + c];
  return y;
}

// Peridynamic stress of a homogeneous deformation at node n: sigma = sum_j t_ij (xi (x) xi)/|xi| V_j.
inline std::array<double, 9> Stress(const Grain& g, const LpsKernel& kernel, const std::vector<double>& y, int n) {
  const auto t = kernel.ForceState(n, y);
  std::array<double, 9> s{};
  for (std::int64_t b = g.offset[n]; b < g.offset[n + 1]; ++b) {
    const int j = g.neighbor[b];
    const double len = g.bond_length_m[b];
    const double taper_v = g.Taper(len) * g.volume_m3[j];
    double xi[3];
    for (int c = 0; c < 3; ++c) xi[c] = g.position_m[3 * j + c] - g.position_m[3 * n + c];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s[3 * r + c] += t[b - g.offset[n]] * xi[r] * xi[c] / len * taper_v;
  }
  return s;
}

inline double VonMises(const std::array<double, 9>& s) {
  const double p = (s[0] + s[4] + s[8]) / 3;
  double j2 = 0;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const double d = s[3 * r + c] - (r == c ? p : 0.0);
      j2 += 0.5 * d * d;
    }
  return std::sqrt(3 * j2);
}

}  // namespace mpdem::calibrate::pd::test_block
