#include "mpdem/calibrate/pd/lps.h"

#include <algorithm>
#include <cmath>

#include "mpdem/engine/error.h"

namespace mpdem::calibrate::pd {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr int kStride = 3;  // A_i, B_i, A4_i per node in ab_
}

std::string ToString(Dilatation dilatation) { return dilatation == Dilatation::kLinear ? "linear" : "finite"; }
std::optional<Dilatation> DilatationFromString(const std::string& name) {
  if (name == "linear") return Dilatation::kLinear;
  if (name == "finite") return Dilatation::kFinite;
  return std::nullopt;
}

LpsKernel::LpsKernel(const Grain& grain, const LpsMaterial& material)
    : grain_(grain), material_(material) {
  const int n = grain.nodes;
  const double delta = grain.horizon_m;
  const double k = material.bulk_modulus_Pa, mu = material.shear_modulus_Pa;
  c_short_ = 270.0 * k / (kPi * delta * delta * delta * delta);
  short_cap_m_ = 1.35 * grain.spacing_m;
  theta_.assign(n, 0.0);
  ab_.assign(kStride * n, 0.0);
  alpha_.resize(n);
  for (int i = 0; i < n; ++i) alpha_[i] = 15.0 * mu / grain.weighted_volume[i];
  // Elastic state: B_i = 15 mu / m_i; A_i (and A4_i) follow theta_i (set by pass 1).
  for (int i = 0; i < n; ++i) ab_[kStride * i + 1] = alpha_[i];
  deformed_length_m_.assign(grain.bonds(), 0.0);
  if (plastic()) {
    psi0_.resize(n);
    for (int i = 0; i < n; ++i) {
      double m2 = 0.0;  // M2_i = sum_j omega^2 |xi|^2 taper V_j
      for (std::int64_t b = grain.offset[i]; b < grain.offset[i + 1]; ++b) {
        const double len = grain.bond_length_m[b];
        m2 += grain.Omega(len) * grain.BondWeight(b) * len * len;
      }
      const double m = grain.weighted_volume[i];
      psi0_[i] = 2.5 * material.yield_stress_Pa * material.yield_stress_Pa * m2 / (m * m);
    }
    edp_.assign(grain.bonds(), 0.0);
    edp_reverse_.assign(grain.bonds(), 0.0);
  }
  if (material.critical_stretch > 0.0) broken_.assign(grain.bonds(), 0);
  if (porous()) {
    theta_plastic_.assign(n, 0.0);
    theta_plastic_trial_.assign(n, 0.0);
  }
  if (stabilized()) {
    // K_i = sum_j omega w xi (x) xi and its inverse (symmetric, xx yy zz xy xz yz); G_i = gamma alpha_i.
    shape_inverse_.resize(6 * n);
    stab_modulus_.resize(n);
    stab_gradient_.assign(9 * n, 0.0);
    for (int i = 0; i < n; ++i) {
      double kk[6] = {0, 0, 0, 0, 0, 0};
      for (std::int64_t b = grain.offset[i]; b < grain.offset[i + 1]; ++b) {
        const int j = grain.neighbor[b];
        const double w = grain.BondWeight(b);
        double xi[3];
        for (int c = 0; c < 3; ++c) xi[c] = grain.position_m[3 * j + c] - grain.position_m[3 * i + c];
        kk[0] += w * xi[0] * xi[0], kk[1] += w * xi[1] * xi[1], kk[2] += w * xi[2] * xi[2];
        kk[3] += w * xi[0] * xi[1], kk[4] += w * xi[0] * xi[2], kk[5] += w * xi[1] * xi[2];
      }
      const double c00 = kk[1] * kk[2] - kk[5] * kk[5], c01 = kk[4] * kk[5] - kk[3] * kk[2],
                   c02 = kk[3] * kk[5] - kk[4] * kk[1];
      const double det = kk[0] * c00 + kk[3] * c01 + kk[4] * c02;
      MPDEM_ASSERT(det > 0.0, "a node's family must span three dimensions for the stabilisation");
      double* ki = &shape_inverse_[6 * i];
      ki[0] = c00 / det;
      ki[1] = (kk[0] * kk[2] - kk[4] * kk[4]) / det;
      ki[2] = (kk[0] * kk[1] - kk[3] * kk[3]) / det;
      ki[3] = c01 / det;
      ki[4] = c02 / det;
      ki[5] = (kk[3] * kk[4] - kk[0] * kk[5]) / det;
      stab_modulus_[i] = 0.0;
    }
  }
  pair_offset_.assign(n + 1, 0);
}

double LpsKernel::CompactionLimit() const {
  // Closing every pore of volume fraction phi: J = 1 - phi, theta = 3 (J^(1/3) - 1).
  return porous() ? 3.0 * (std::cbrt(1.0 - material_.porosity) - 1.0) : 0.0;
}

std::int64_t LpsKernel::bytes_per_bond() const {
  // neighbour, |xi| (Grain) and |Y| (pass 1 -> pass 2); the weight is recomputed.
  std::int64_t bytes = sizeof(std::int32_t) + 2 * sizeof(double);
  if (plastic()) bytes += 2 * sizeof(double);  // e^dp of both directions
  if (!broken_.empty()) bytes += 1;
  return bytes;
}

template <class F>
void LpsKernel::Dispatch(F&& f) const {
  const bool inverse = grain_.influence == Influence::kInverseLength;
  const bool taper = grain_.partial_volume, plastic_state = plastic(), fracture = !broken_.empty();
  const bool finite = material_.dilatation == Dilatation::kFinite, stab = stabilized();
  auto by_stab = [&]<bool I, bool T, bool P, bool Fr, bool X>() {
    if (stab) f.template operator()<I, T, P, Fr, X, true>(); else f.template operator()<I, T, P, Fr, X, false>();
  };
  auto by_finite = [&]<bool I, bool T, bool P, bool Fr>() {
    if (finite) by_stab.template operator()<I, T, P, Fr, true>(); else by_stab.template operator()<I, T, P, Fr, false>();
  };
  auto by_fracture = [&]<bool I, bool T, bool P>() {
    if (fracture) by_finite.template operator()<I, T, P, true>(); else by_finite.template operator()<I, T, P, false>();
  };
  auto by_plastic = [&]<bool I, bool T>() {
    if (plastic_state) by_fracture.template operator()<I, T, true>(); else by_fracture.template operator()<I, T, false>();
  };
  auto by_taper = [&]<bool I>() {
    if (taper) by_plastic.template operator()<I, true>(); else by_plastic.template operator()<I, false>();
  };
  if (inverse) by_taper.template operator()<true>(); else by_taper.template operator()<false>();
}

void LpsKernel::ThetaPass(const double* y, int threads) {
  Dispatch([&]<bool I, bool T, bool P, bool F, bool X, bool S>() { ThetaPassT<I, T, P, F, X, S>(y, threads); });
}

template <bool kInverse, bool kTaper, bool kPlastic, bool kFracture, bool kFinite, bool kStab>
void LpsKernel::ThetaPassT(const double* y, int threads) {
  const Grain& g = grain_;
  const std::int64_t* off = g.offset.data();
  const std::int32_t* nb = g.neighbor.data();
  const double* len_of = g.bond_length_m.data();
  const double* vol = g.volume_m3.data();
  const double* edp = edp_.data();
  const double* x = g.position_m.data();
  double* rlen = deformed_length_m_.data();
  const double sc = material_.critical_stretch;
  std::uint8_t* broken = broken_.data();
  const double k = material_.bulk_modulus_Pa, mu = material_.shear_modulus_Pa;
  const bool porous = this->porous();
  const double crush_p = material_.crush_pressure_Pa, crush_h = material_.crush_hardening_Pa;
  const double crush_limit = CompactionLimit();
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < g.nodes; ++i) {
    const double xi0 = y[3 * i], xi1 = y[3 * i + 1], xi2 = y[3 * i + 2];
    // acc: sum w |xi| e (linear) or sum w |xi| e* (finite); lin: sum w |xi| (e - e^dp) for D_i.
    double acc = 0.0, lin = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    double nm[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};  // sum_j omega w Y (x) xi (stabilised only)
    double yy = 0.0;                              // sum_j omega w |Y|^2 (stabilised only)
    for (std::int64_t b = off[i]; b < off[i + 1]; ++b) {
      const int j = nb[b];
      const double d0 = y[3 * j] - xi0, d1 = y[3 * j + 1] - xi1, d2 = y[3 * j + 2] - xi2;
      const double r = std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
      rlen[b] = r;
      const double len = len_of[b];
      if constexpr (kStab) {
        const double ow = (kTaper ? g.Taper(len) : 1.0) * vol[j] / (kInverse ? len : 1.0);
        const double x0 = (x[3 * j] - x[3 * i]) * ow, x1 = (x[3 * j + 1] - x[3 * i + 1]) * ow,
                     x2 = (x[3 * j + 2] - x[3 * i + 2]) * ow;
        nm[0] += d0 * x0, nm[1] += d0 * x1, nm[2] += d0 * x2;
        nm[3] += d1 * x0, nm[4] += d1 * x1, nm[5] += d1 * x2;
        nm[6] += d2 * x0, nm[7] += d2 * x1, nm[8] += d2 * x2;
        yy += ow * (d0 * d0 + d1 * d1 + d2 * d2);
      }
      const double e = r - len;
      if constexpr (kFracture) {
        // Both copies of a bond see the same stretch (exact negation), so both break together.
        if (!broken[b] && e > sc * len) broken[b] = 1;
        if (broken[b]) continue;
      }
      const double tv = (kTaper ? g.Taper(len) : 1.0) * vol[j];  // taper V_j
      const double wl = kInverse ? tv : tv * len;                  // omega |xi| taper V_j
      if constexpr (kFinite) {
        const double c = len / r;
        acc += wl * len * (1.0 - c * c * c) * (1.0 / 3.0);
        lin += wl * (kPlastic ? e - edp[b] : e);
      } else {
        acc += wl * e;
      }
      if constexpr (kPlastic) {
        const double ep = e - edp[b];
        if constexpr (kInverse) {  // omega w = taper V_j / |xi|^2
          const double q = ep / len;
          s1 += tv * q * q;
          s2 += tv * q;
          s3 += tv;
        } else {
          s1 += tv * ep * ep;
          s2 += tv * ep * len;
          s3 += tv * len * len;
        }
      }
    }
    const double m = g.weighted_volume[i];
    double theta = 3.0 * acc / m, slope = 1.0;  // slope: d theta / d theta* (finite)
    if constexpr (kFinite) {
      const double x = 1.0 - theta, root = std::cbrt(x);  // theta* < 1 since e* < |xi|/3
      theta = 3.0 * (1.0 / root - 1.0);
      slope = 1.0 / (x * root);
    }
    theta_[i] = theta;
    // Porous crush (volumetric return): tp = theta^p, the committed compaction plus this trial's.
    double tp = 0.0;
    if (porous) {
      const double committed = theta_plastic_[i];
      const double p_trial = -k * (theta - committed);
      const double p_crush = crush_p + crush_h * (-committed);
      tp = committed;
      if (p_trial > p_crush) {
        tp = std::max(crush_limit, committed - (p_trial - p_crush) / (k + crush_h));
      }
      theta_plastic_trial_[i] = tp;
    }
    double kv = k * (theta - tp);  // k (theta - theta^p) = -pressure; + dW^s/dtheta when stabilised
    if constexpr (kStab) {
      // G_i F_i with F_i = N_i K_i^-1, the least-squares deformation gradient of the family.
      const double* ki = &shape_inverse_[6 * i];  // xx yy zz xy xz yz
      // G_i = gamma alpha_i (p_i/mu)^2, p_i = max(0, -k theta_i): the stiffness the mode needs
      // grows with the pressure that drives it; nil and flat at p = 0, so the unconfined (Hertz)
      // regime is untouched and the force has no kink. p_i is that of the total dilatation (for
      // a porous grain an upper bound of the pressure), so G_i is a smooth function of theta_i
      // alone and the force below stays the energy's gradient while pores crush.
      const double pressure = std::max(0.0, -k * theta);
      const double gi = material_.stabilization * alpha_[i] * pressure * pressure / (mu * mu);
      stab_modulus_[i] = gi;
      double* hi = &stab_gradient_[9 * i];
      double fn = 0.0;  // tr(N K^-1 N^T) = sum_j omega w |F_i xi|^2
      for (int r = 0; r < 3; ++r) {
        const double a0 = nm[3 * r], a1 = nm[3 * r + 1], a2 = nm[3 * r + 2];
        const double f0 = a0 * ki[0] + a1 * ki[3] + a2 * ki[4], f1 = a0 * ki[3] + a1 * ki[1] + a2 * ki[5],
                     f2 = a0 * ki[4] + a1 * ki[5] + a2 * ki[2];
        hi[3 * r] = gi * f0;
        hi[3 * r + 1] = gi * f1;
        hi[3 * r + 2] = gi * f2;
        fn += a0 * f0 + a1 * f1 + a2 * f2;
      }
      // G_i depends on theta_i: W^s_i = G_i Z_i / 2 with Z_i = sum omega w |Y - F_i xi|^2 =
      // sum omega w |Y|^2 - tr(N K^-1 N^T) adds (dG_i/dtheta) Z_i / 2 to dW_i/dtheta, so that the
      // force stays the gradient of the energy.
      // dG_i/dtheta = -2 gamma alpha_i p k / mu^2.
      if (gi > 0.0) kv -= material_.stabilization * alpha_[i] * pressure * k / (mu * mu) * std::max(0.0, yy - fn);
    }
    double* abi = &ab_[kStride * i];
    if constexpr (!kPlastic) {
      if constexpr (kFinite) {
        const double a = alpha_[i];
        abi[0] = -a * theta / 3.0;
        abi[2] = 3.0 * slope * (kv - a * (lin - theta * m / 3.0) / 3.0) / m;
      } else {
        abi[0] = porous ? 3.0 * kv / m - 5.0 * mu * theta / m : (3.0 * k - 5.0 * mu) * theta / m;
      }
    } else {
      // Radial return (Mitchell): s = min(1, sqrt(2 psi0) / |t_trial|), |t_trial| = alpha sqrt(norm2).
      const double th3 = theta / 3.0;
      const double norm2 = std::max(0.0, s1 - 2.0 * th3 * s2 + th3 * th3 * s3);
      const double a = alpha_[i];
      const double trial = a * std::sqrt(norm2);
      const double limit = std::sqrt(2.0 * psi0_[i]);
      const double s = trial > limit ? limit / trial : 1.0;
      if constexpr (kFinite) {
        abi[0] = -s * a * th3;
        abi[2] = 3.0 * slope * (kv - s * a * (lin - th3 * m) / 3.0) / m;
      } else {
        abi[0] = 3.0 * kv / m - s * a * th3;
      }
      abi[1] = s * a;
    }
  }
}

void LpsKernel::ComputeForce(std::span<const double> y_span, std::span<double> force, int threads) {
  const Grain& g = grain_;
  MPDEM_ASSERT(y_span.size() == 3 * static_cast<std::size_t>(g.nodes) && force.size() == y_span.size(),
               "positions and forces must be [3n]");
  const double* y = y_span.data();
  double* f = force.data();
  Dispatch([&]<bool I, bool T, bool P, bool F, bool X, bool S>() {
    ThetaPassT<I, T, P, F, X, S>(y, threads);
    ForcePassT<I, T, P, F, X, S>(y, f, threads);
  });
}

template <bool kInverse, bool kTaper, bool kPlastic, bool kFracture, bool kFinite, bool kStab>
void LpsKernel::ForcePassT(const double* y, double* f, int threads) const {
  const Grain& g = grain_;
  const std::int64_t* off = g.offset.data();
  const std::int32_t* nb = g.neighbor.data();
  const double* len_of = g.bond_length_m.data();
  const double* rlen = deformed_length_m_.data();
  const double* ab = ab_.data();
  const double* vol = g.volume_m3.data();
  const double* edp = edp_.data();
  const double* edp_rev = edp_reverse_.data();
  const std::uint8_t* broken = broken_.data();
  const double* x = g.position_m.data();
  const bool repulsion = material_.repulsion;
  const double cs_over_delta = c_short_ / g.horizon_m, cap = short_cap_m_;
  const double rep_ratio = material_.bonded_repulsion_ratio;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < g.nodes; ++i) {
    const double xi0 = y[3 * i], xi1 = y[3 * i + 1], xi2 = y[3 * i + 2];
    const double ai = ab[kStride * i], bi = ab[kStride * i + 1], a4i = ab[kStride * i + 2];
    double f0 = 0.0, f1 = 0.0, f2 = 0.0;
    const double gi = kStab ? stab_modulus_[i] : 0.0;
    const double* hi = kStab ? &stab_gradient_[9 * i] : nullptr;
    for (std::int64_t b = off[i]; b < off[i + 1]; ++b) {
      const int j = nb[b];
      const double d0 = y[3 * j] - xi0, d1 = y[3 * j + 1] - xi1, d2 = y[3 * j + 2] - xi2;
      const double r = rlen[b], len = len_of[b];
      const double e = r - len;
      // num / (omega^-1 |Y|) = (t_ij + t_ji) taper V_j / |Y| - repulsion / |Y|; omega^-1 = |xi| or 1.
      double num = 0.0;
      if (!kFracture || !broken[b]) {
        const double tv = (kTaper ? g.Taper(len) : 1.0) * vol[j];
        const double bj = ab[kStride * j + 1];
        double bracket = (ai + ab[kStride * j]) * len + (bi + bj) * e;
        if constexpr (kFinite) {
          const double c = len / r, c2 = c * c;
          bracket += (a4i + ab[kStride * j + 2]) * c2 * c2 * len;
        }
        if constexpr (kPlastic) bracket -= bi * edp[b] + bj * edp_rev[b];
        num = tv * bracket;
      }
      if (repulsion) {
        const double dmin = std::min(rep_ratio * len, cap);
        if (r < dmin) num -= cs_over_delta * (dmin - r) * vol[j] * (kInverse ? len : 1.0);
      }
      const double s = num / (kInverse ? len * r : r);
      f0 += s * d0;
      f1 += s * d1;
      f2 += s * d2;
      if constexpr (kStab) {
        // omega w [(G_i + G_j) Y - (G_i F_i + G_j F_j) xi]: the non-affine part of the bond.
        if (!kFracture || !broken[b]) {
          const double ow = (kTaper ? g.Taper(len) : 1.0) * vol[j] / (kInverse ? len : 1.0);
          const double* hj = &stab_gradient_[9 * j];
          const double gsum = gi + stab_modulus_[j];
          const double x0 = x[3 * j] - x[3 * i], x1 = x[3 * j + 1] - x[3 * i + 1], x2 = x[3 * j + 2] - x[3 * i + 2];
          f0 += ow * (gsum * d0 - (hi[0] + hj[0]) * x0 - (hi[1] + hj[1]) * x1 - (hi[2] + hj[2]) * x2);
          f1 += ow * (gsum * d1 - (hi[3] + hj[3]) * x0 - (hi[4] + hj[4]) * x1 - (hi[5] + hj[5]) * x2);
          f2 += ow * (gsum * d2 - (hi[6] + hj[6]) * x0 - (hi[7] + hj[7]) * x1 - (hi[8] + hj[8]) * x2);
        }
      }
    }
    if (repulsion) {
      for (std::int64_t p = pair_offset_[i]; p < pair_offset_[i + 1]; ++p) {
        const int j = pair_neighbor_[p];
        const double d0 = y[3 * j] - xi0, d1 = y[3 * j + 1] - xi1, d2 = y[3 * j + 2] - xi2;
        const double r = std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
        if (r >= cap) continue;
        const double s = -cs_over_delta * (cap - r) * vol[j] / r;
        f0 += s * d0;
        f1 += s * d1;
        f2 += s * d2;
      }
    }
    f[3 * i] = f0;
    f[3 * i + 1] = f1;
    f[3 * i + 2] = f2;
  }
}

void LpsKernel::RefreshReversePlastic(int threads) {
  const Grain& g = grain_;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < g.nodes; ++i)
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      const int j = g.neighbor[b];
      const auto begin = g.neighbor.begin() + g.offset[j], end = g.neighbor.begin() + g.offset[j + 1];
      const auto it = std::lower_bound(begin, end, i);
      MPDEM_ASSERT(it != end && *it == i, "families must be symmetric");
      edp_reverse_[b] = edp_[it - g.neighbor.begin()];
    }
}

LpsEnergies LpsKernel::Energies(std::span<const double> y_span, int threads,
                                std::vector<double>* density) {
  const Grain& g = grain_;
  const double* y = y_span.data();
  ThetaPass(y, threads);
  const double k = material_.bulk_modulus_Pa;
  const bool fracture = !broken_.empty(), plastic_state = plastic();
  const double cs_over_delta = c_short_ / g.horizon_m, cap = short_cap_m_;
  const double rep_ratio = material_.bonded_repulsion_ratio;
  std::vector<double> strain(g.nodes), dissipation(g.nodes), repulsion(g.nodes);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < g.nodes; ++i) {
    const double xi0 = y[3 * i], xi1 = y[3 * i + 1], xi2 = y[3 * i + 2];
    const double th3 = theta_[i] / 3.0;
    double dev = 0.0, rep = 0.0, stab = 0.0;  // sum w (e^d - e^dp)^2 ; sum V_j (d - r)^2 ; sum w |z|^2
    // F_i = (G_i F_i) / G_i from pass 1, once per node.
    const double gi = stabilized() ? stab_modulus_[i] : 0.0;
    double fi[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    if (gi > 0.0)
      for (int q = 0; q < 9; ++q) fi[q] = stab_gradient_[9 * i + q] / gi;
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      const int j = g.neighbor[b];
      const double len = g.bond_length_m[b];
      const double r = deformed_length_m_[b];  // |Y| at y, from the ThetaPass above
      if (!fracture || !broken_[b]) {
        const double ed = r - len - th3 * len - (plastic_state ? edp_[b] : 0.0);
        dev += g.BondWeight(b) * ed * ed;
      }
      const double dmin = std::min(rep_ratio * len, cap);
      if (material_.repulsion && r < dmin) rep += g.volume_m3[j] * (dmin - r) * (dmin - r);
      if (gi > 0.0 && (!fracture || !broken_[b])) {
        double z2 = 0.0;  // |z|^2, z = Y - F_i xi
        for (int a = 0; a < 3; ++a) {
          double za = y[3 * j + a] - y[3 * i + a];
          for (int c = 0; c < 3; ++c) za -= fi[3 * a + c] * (g.position_m[3 * j + c] - g.position_m[3 * i + c]);
          z2 += za * za;
        }
        stab += g.BondWeight(b) * z2;
      }
    }
    if (material_.repulsion)
      for (std::int64_t p = pair_offset_[i]; p < pair_offset_[i + 1]; ++p) {
        const int j = pair_neighbor_[p];
        const double d0 = y[3 * j] - xi0, d1 = y[3 * j + 1] - xi1, d2 = y[3 * j + 2] - xi2;
        const double r = std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
        if (r < cap) rep += g.volume_m3[j] * (cap - r) * (cap - r);
      }
    // W_i = k theta^2/2 + (alpha/2) s^2 sum w (e^d - e^dp)^2 ; after the return
    // e^d - e^dp_new = s (e^d - e^dp), and the plastic work is s (1 - s) alpha sum w (.)^2.
    const double s = ab_[kStride * i + 1] / alpha_[i];
    const double vi = g.volume_m3[i];
    const double tv = porous() ? theta_[i] - theta_plastic_trial_[i] : theta_[i];  // elastic volume strain
    strain[i] = vi * (0.5 * k * tv * tv + 0.5 * alpha_[i] * s * s * dev +
                      (stabilized() ? 0.5 * stab_modulus_[i] * stab : 0.0));
    dissipation[i] = vi * s * (1.0 - s) * alpha_[i] * dev;
    // Crush work of this trial: the mean of the crush pressures at its ends times the compaction.
    if (porous()) {
      const double p_start = material_.crush_pressure_Pa + material_.crush_hardening_Pa * (-theta_plastic_[i]);
      dissipation[i] += vi * 0.5 * (p_start - k * tv) * (theta_plastic_[i] - theta_plastic_trial_[i]);
    }
    // Each pair is seen from both ends: pair energy c_S V_i V_j (d - r)^2 / (2 delta).
    repulsion[i] = vi * 0.25 * cs_over_delta * rep;
  }
  if (density) {
    density->resize(g.nodes);
    for (int i = 0; i < g.nodes; ++i) (*density)[i] = strain[i] / g.volume_m3[i];
  }
  LpsEnergies out;  // fixed-order sums: identical for any thread count
  for (int i = 0; i < g.nodes; ++i) {
    out.strain_J += strain[i];
    out.dissipation_J += dissipation[i];
    out.repulsion_J += repulsion[i];
  }
  return out;
}

std::vector<double> LpsKernel::ForceState(int i, std::span<const double> y_span) const {
  const Grain& g = grain_;
  const double* y = y_span.data();
  std::vector<double> t;
  for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
    const int j = g.neighbor[b];
    double r2 = 0.0;
    for (int a = 0; a < 3; ++a) r2 += (y[3 * j + a] - y[3 * i + a]) * (y[3 * j + a] - y[3 * i + a]);
    const double len = g.bond_length_m[b];
    const bool intact = broken_.empty() || !broken_[b];
    const double edp = plastic() ? edp_[b] : 0.0;
    // t_ij = omega ((A_i + A4_i c^4) |xi| + B_i (e - e^dp)); A4_i = 0 for the linear dilatation.
    const double r = std::sqrt(r2), c = len / r;
    const double* abi = &ab_[kStride * i];
    t.push_back(intact ? g.Omega(len) * ((abi[0] + abi[2] * c * c * c * c) * len + abi[1] * (r - len - edp)) : 0.0);
  }
  return t;
}

double LpsKernel::CommitPlastic(std::span<const double> y_span, int threads) {
  if (!plastic() && !porous()) return 0.0;
  // Energies runs pass 1 at y: theta_, the return factors and |Y| per bond are those of y.
  const double dissipation = Energies(y_span, threads).dissipation_J;
  const Grain& g = grain_;
  if (porous()) theta_plastic_ = theta_plastic_trial_;
  if (!plastic()) return dissipation;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < g.nodes; ++i) {
    const double s = ab_[kStride * i + 1] / alpha_[i];
    if (s >= 1.0) continue;
    const double th3 = theta_[i] / 3.0;
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      if (!broken_.empty() && broken_[b]) continue;
      const double len = g.bond_length_m[b];
      const double ed = deformed_length_m_[b] - len - th3 * len;
      edp_[b] += (1.0 - s) * (ed - edp_[b]);
    }
  }
  RefreshReversePlastic(threads);
  return dissipation;
}

void LpsKernel::BuildShortRangePairs(std::span<const double> y_span, double radius_m) {
  const Grain& g = grain_;
  const int n = g.nodes;
  const double* y = y_span.data();
  pair_offset_.assign(n + 1, 0);
  pair_neighbor_.clear();
  if (!material_.repulsion) return;
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], y[3 * i + c]);
      hi[c] = std::max(hi[c], y[3 * i + c]);
    }
  int dims[3];
  for (int c = 0; c < 3; ++c) dims[c] = std::max(1, static_cast<int>((hi[c] - lo[c]) / radius_m) + 1);
  auto cell_of = [&](int i, int c) {
    return std::min(dims[c] - 1, static_cast<int>((y[3 * i + c] - lo[c]) / radius_m));
  };
  const std::int64_t cells = static_cast<std::int64_t>(dims[0]) * dims[1] * dims[2];
  std::vector<std::int64_t> start(cells + 1, 0);
  std::vector<std::int64_t> cell(n);
  for (int i = 0; i < n; ++i) {
    cell[i] = (static_cast<std::int64_t>(cell_of(i, 2)) * dims[1] + cell_of(i, 1)) * dims[0] + cell_of(i, 0);
    ++start[cell[i] + 1];
  }
  for (std::int64_t c = 0; c < cells; ++c) start[c + 1] += start[c];
  std::vector<int> sorted(n);
  {
    std::vector<std::int64_t> fill(start.begin(), start.end() - 1);
    for (int i = 0; i < n; ++i) sorted[fill[cell[i]]++] = i;
  }
  const double r2max = radius_m * radius_m;
  std::vector<std::vector<std::int32_t>> found(n);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    const int ci[3] = {cell_of(i, 0), cell_of(i, 1), cell_of(i, 2)};
    const auto fam_begin = g.neighbor.begin() + g.offset[i];
    const auto fam_end = g.neighbor.begin() + g.offset[i + 1];
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int cx = ci[0] + dx, cy = ci[1] + dy, cz = ci[2] + dz;
          if (cx < 0 || cy < 0 || cz < 0 || cx >= dims[0] || cy >= dims[1] || cz >= dims[2]) continue;
          const std::int64_t c = (static_cast<std::int64_t>(cz) * dims[1] + cy) * dims[0] + cx;
          for (std::int64_t q = start[c]; q < start[c + 1]; ++q) {
            const int j = sorted[q];
            if (j == i) continue;
            double r2 = 0.0;
            for (int a = 0; a < 3; ++a) r2 += (y[3 * j + a] - y[3 * i + a]) * (y[3 * j + a] - y[3 * i + a]);
            if (r2 > r2max) continue;
            if (std::binary_search(fam_begin, fam_end, j)) continue;  // bonded: handled in the bond loop
            found[i].push_back(j);
          }
        }
    std::sort(found[i].begin(), found[i].end());
  }
  for (int i = 0; i < n; ++i) pair_offset_[i + 1] = pair_offset_[i] + static_cast<std::int64_t>(found[i].size());
  pair_neighbor_.reserve(pair_offset_[n]);
  for (int i = 0; i < n; ++i) pair_neighbor_.insert(pair_neighbor_.end(), found[i].begin(), found[i].end());
}

std::vector<double> LpsKernel::StiffnessBound() const {
  const Grain& g = grain_;
  const int n = g.nodes;
  const double k = material_.bulk_modulus_Pa, mu = material_.shear_modulus_Pa;
  // |M_a| * |M|_1 <= (1 + sqrt 3)/2 bounds a row of the 3x3 block M (x) M.
  const double row = 0.5 * (1.0 + std::sqrt(3.0));
  std::vector<double> c(n), p(n);  // |dA_i/dtheta_i| and sum_l |d theta_i / d y_l|
  for (int i = 0; i < n; ++i) {
    const double m = g.weighted_volume[i];
    // Linear: A_i = (3k - 5 mu) theta/m; finite: 3k theta/m on the c^4 term and -5 mu theta/m.
    c[i] = (material_.dilatation == Dilatation::kFinite ? 3.0 * k + 5.0 * mu : std::abs(3.0 * k - 5.0 * mu)) / m;
    double s = 0.0;
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) s += g.BondWeight(b) * g.bond_length_m[b];
    p[i] = 3.0 * s / m;
  }
  std::vector<double> bound(n);
  const double cs_over_delta = c_short_ / g.horizon_m;
  for (int i = 0; i < n; ++i) {
    double direct = 0.0, coupling = 0.0, rep = 0.0, stab = 0.0;
    // The stabilisation modulus follows the pressure; bound it at p = 2 mu (some 3.6 GPa for
    // the default grain: the pressure cap).
    const double stab_bound = material_.stabilization * alpha_[i] * 4.0;
    double sx = 0.0, sy = 0.0, sz = 0.0;  // S_i = sum_j w |xi| M_ij (zero inside the body)
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      const int j = g.neighbor[b];
      const double len = g.bond_length_m[b], w = g.BondWeight(b);
      direct += w * (alpha_[i] + alpha_[j]);
      coupling += w * len * c[j] * p[j];
      for (int a = 0; a < 3; ++a) {
        const double d = (g.position_m[3 * j + a] - g.position_m[3 * i + a]) / len * w * len;
        (a == 0 ? sx : a == 1 ? sy : sz) += d;
      }
      if (material_.repulsion && material_.bonded_repulsion_ratio * len <= short_cap_m_) rep += cs_over_delta * g.volume_m3[j];
      if (stabilized()) stab += 2.0 * w * stab_bound;
    }
    const double s_norm = std::sqrt(sx * sx + sy * sy + sz * sz);
    // Diagonal block plus off-diagonal blocks: twice the bond sum (Gershgorin).
    bound[i] = row * (2.0 * direct + 2.0 * rep + 2.0 * coupling + 2.0 * c[i] * s_norm * p[i]) + 2.0 * stab;
  }
  return bound;
}

double LpsKernel::MinBondRatio(std::span<const double> y_span) const {
  const Grain& g = grain_;
  const double* y = y_span.data();
  const double* x = g.position_m.data();
  double lowest = 1e300;
  for (int i = 0; i < g.nodes; ++i)
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      const int j = g.neighbor[b];
      double dot = 0.0;
      for (int a = 0; a < 3; ++a) dot += (y[3 * j + a] - y[3 * i + a]) * (x[3 * j + a] - x[3 * i + a]);
      lowest = std::min(lowest, dot / (g.bond_length_m[b] * g.bond_length_m[b]));
    }
  return lowest;
}

std::vector<double> LpsKernel::NodeDamage() const {
  const Grain& g = grain_;
  std::vector<double> damage(g.nodes, 0.0);
  if (broken_.empty()) return damage;
  for (int i = 0; i < g.nodes; ++i) {
    double total = 0.0, lost = 0.0;
    for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
      const double w = g.BondWeight(b);
      total += w;
      if (broken_[b]) lost += w;
    }
    damage[i] = total > 0 ? lost / total : 0.0;
  }
  return damage;
}

}  // namespace mpdem::calibrate::pd
