// Linear peridynamic solid with Mitchell's deviatoric plasticity, critical-stretch fracture and
// short-range node-node repulsion (docs/design.md §3.2-3.3).
//
// LPS (Silling et al., J. Elasticity 88:151, 2007), with e = |Y| - |xi| and w = omega*taper*V_j:
//   m_i     = sum_j w |xi|^2
//   theta_i = (3/m_i) sum_j w |xi| e
//   t_ij    = (3k theta_i/m_i) omega |xi| + t^d_ij,   t^d = alpha omega (e^d - e^dp),
//   e^d     = e - theta_i |xi|/3,   alpha_i = 15 mu / m_i
//   L_i     = sum_j (t_ij + t_ji) M_ij taper V_j
// Plasticity (Mitchell, SAND2011-3166): yield f = |t^d|^2/2 - psi0 with the state norm
// |t|^2 = sum_j t_j^2 taper V_j; radial return t^d = s t^d_trial, s = min(1, sqrt(2 psi0)/|t_trial|),
// e^dp <- e^dp + (1 - s)(e^d - e^dp) (equal to Mitchell's e^dp + dlambda t^d for omega = 1).
// psi0_i = (5/2) sigma_Y^2 M2_i / m_i^2 with M2_i = sum_j omega^2 |xi|^2 taper V_j: this is the
// value for which a uniform deviatoric strain yields at von Mises stress sigma_Y for any omega;
// for omega = 1 and the continuum m = 4 pi delta^5/5 it is Mitchell's 25 sigma_Y^2/(8 pi delta^5).
// Both reduce to one bond scalar per pair,
//   t_ij + t_ji = omega [(A_i + A_j)|xi| + (B_i + B_j) e - B_i e^dp_ij - B_j e^dp_ji],
//   A_i = 3k theta_i/m_i - s_i alpha_i theta_i/3,   B_i = s_i alpha_i,
// evaluated in gather form: pass 1 theta (and s), pass 2 each node sums its own bonds, so the
// result is bitwise identical for any thread count. Pass 1 stores |Y| per bond for pass 2 (one
// square root per bond and evaluation) and also yields the trial norm, expanded in sums over
// e' = e - e^dp so that no third pass is needed:
//   sum omega w (e' - theta|xi|/3)^2 = S1 - 2 (theta/3) S2 + (theta/3)^2 S3,
//   S1 = sum omega w e'^2, S2 = sum omega w e'|xi|, S3 = sum omega w |xi|^2.
// Bond weights omega taper V_j are recomputed from |xi| and V_j (Grain::BondWeight); the loops
// are instantiated per influence function, taper, plasticity and fracture, so they carry no
// per-bond branch on the model.
// Finite dilatation (the default; docs/design.md §3.2): the linear theta above grows under an
// isochoric simple shear, theta = theta_0 + (2/5) lambda gamma^2 for a full family compressed by
// lambda, so a pressure p adds -(4/5) p gamma^2 / 2 to the energy of a shear and a grain confined
// beyond p ~ 1.25 mu (any p once plastic) shears apart. Instead theta is built from the bond
// measure e* = |xi| (1 - c^3)/3, c = |xi|/|Y|, whose dilatation
//   theta*_i = (3/m_i) sum_j w |xi| e*,  exactly 1 - 1/J for a uniform deformation J,
// has no second-order response to simple shear; it is mapped back to the linear scale,
//   theta_i = 3 ((1 - theta*_i)^(-1/3) - 1)    (= 3 (lambda - 1) for a uniform stretch lambda),
// so that the energy W_i = k theta^2/2 + (alpha/2) sum w (e^d - e^dp)^2 and the uniform
// pressure-volume response are those of the linear solid. The force from W_i:
//   t_ij = A4_i c^4 omega |xi| + A_i omega |xi| + B_i omega (e - e^dp),
//   A4_i = 3 theta'_i (k theta_i - B_i D_i/3)/m_i,  A_i = -B_i theta_i/3,  B_i = s_i alpha_i,
//   D_i = sum_j w |xi| (e - theta_i |xi|/3 - e^dp),  theta' = (1 - theta*)^(-4/3),
// with de*/d|Y| = c^4; D_i vanishes for a uniform deformation.
// Non-affine stabilisation (optional, gamma > 0): a lattice of nodes can fail by a mode in
// which bonds rotate against their neighbours (found in confined plastic grains: bonds between
// the surface shell and the next one turned by 60-85 degrees, then inverted) that neither the
// deviatoric force state (capped by yield) nor the repulsion resists. With the least-squares
// deformation gradient of each family, F_i = (sum_j omega w Y (x) xi) K_i^-1, K_i =
// sum_j omega w xi (x) xi, the energy
//   W^s_i = (G_i/2) sum_j omega w |Y - F_i xi|^2,   G_i = gamma alpha_i (p_i/mu)^2,
// penalises only the non-affine part of the deformation: it is zero for any homogeneous
// deformation (so uniform dilation, simple shear and rigid motion are unchanged) and, F_i being
// the minimiser, its force needs no derivative of F_i:
//   L_i += sum_j omega w [(G_i + G_j) Y - (G_i F_i + G_j F_j) xi],
// and G_i's dependence on theta_i (through p_i = max(0, -k theta_i), zero in tension: the mode
// is driven by pressure) adds (dG_i/dtheta) Z_i/2 to dW_i/dtheta, with
// Z_i = sum_j omega w |Y|^2 - tr(N_i K_i^-1 N_i^T).
// (the hourglass control of correspondence models, Littlewood, ASME IMECE2011-64236; Silling,
// Comput. Methods Appl. Mech. Engrg. 322:42, 2017, applied here to the LPS solid). It is
// elastic: plastic flow is affine at the family scale.
// Porous crush (optional): a granule's pores close under pressure. Each node carries a plastic
// volume strain theta^p <= 0 (linear scale); the pressure is p = -k (theta - theta^p) and may
// not exceed the crush pressure p_c = p_c0 + H_c (-theta^p) (linear hardening with
// compaction), by the return theta^p <- theta^p - (p_trial - p_c)/(k + H_c), until the pores
// are closed at theta^p = 3 ((1 - phi)^(1/3) - 1) (phi the porosity); then the node is solid.
// A volumetric cap model in the spirit of the P-alpha crush (Herrmann, J. Appl. Phys. 40:2490,
// 1969) and of the cap of Drucker-Prager/Cap models of powders; committed with e^dp.
// Repulsion (EMU / LAMMPS peri): pairs closer than d_ij = min(rho_b |xi0|, 1.35 h), bonded or
// not (rho_b = bonded_repulsion_ratio, 0.9 in EMU; non-bonded pairs use 1.35 h), push apart with force density c_S (d_ij - r)/delta V_j, c_S = 270 k/(pi delta^4).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <span>
#include <vector>

#include "mpdem/calibrate/pd/grain.h"

namespace mpdem::calibrate::pd {

enum class Dilatation { kLinear, kFinite };
std::string ToString(Dilatation dilatation);
std::optional<Dilatation> DilatationFromString(const std::string& name);

struct LpsMaterial {
  double bulk_modulus_Pa = 0.0;
  double shear_modulus_Pa = 0.0;
  double yield_stress_Pa = 0.0;   // 0: elastic
  double critical_stretch = 0.0;  // 0: no fracture
  bool repulsion = true;
  // rho_b above: a bond shorter than rho_b |xi0| also engages the repulsion. 0.8: EMU's 0.9
  // engages it in confinement (bonds compressed > 10%) but not in uniform compression to the
  // same volume, and adds 8% to the confined force at every resolution (data/pd/README.md).
  double bonded_repulsion_ratio = 0.8;
  // kLinear: Silling's theta (LAMMPS peri/lps); kFinite: stable under confinement (above).
  Dilatation dilatation = Dilatation::kFinite;
  // gamma of the non-affine stabilisation (above); 0: off. 0.2 (with the contact radius that
  // follows the stretch and bonded_repulsion_ratio 0.8): no lattice collapse up to the pressure
  // cap in any loading case at nodes_across 28 (0.1: the plastic ratio:0.5 grain collapses at
  // eps 0.28), with little stiffening of the confined grain (data/pd/README.md).
  double stabilization = 0.2;
  // Porous crush (above); off when crush_pressure_Pa is 0.
  double crush_pressure_Pa = 0.0;
  double crush_hardening_Pa = 0.0;
  double porosity = 0.0;  // pore volume fraction: the most the crush can compact
};

struct LpsEnergies {
  double strain_J = 0.0;      // elastic energy of the bonds, sum_i V_i W_i
  double repulsion_J = 0.0;   // short-range node-node contact energy
  double dissipation_J = 0.0; // plastic work of the trial return, sum t^d (e^dp_new - e^dp) V V
};

class LpsKernel {
 public:
  LpsKernel(const Grain& grain, const LpsMaterial& material);

  // Force density L [3n] (N/m^3) at positions y [3n], with the trial plastic state returned
  // from the committed one. Breaks bonds beyond the critical stretch (irreversible).
  void ComputeForce(std::span<const double> y, std::span<double> force, int threads);

  // Energies at y (after the same trial return as ComputeForce); `density` (optional, [n])
  // receives the strain energy density W_i (J/m^3).
  LpsEnergies Energies(std::span<const double> y, int threads, std::vector<double>* density = nullptr);

  // Force state t_ij (N/m^6) of node i's bonds at y, after ComputeForce or Energies at y.
  std::vector<double> ForceState(int i, std::span<const double> y) const;

  // Makes the trial plastic state at y the committed one; returns the dissipation increment.
  double CommitPlastic(std::span<const double> y, int threads);

  // Non-bonded pairs within `radius_m` at y; they join the repulsion until the next rebuild.
  void BuildShortRangePairs(std::span<const double> y, double radius_m);

  // Diagonal Gershgorin bound of the stiffness d L_i / d y_j (N/m^4) per node, from bonds,
  // the dilatation coupling and the repulsion (Kilic & Madenci 2010 relaxation masses).
  std::vector<double> StiffnessBound() const;

  // Smallest (Y . xi)/|xi|^2 over all bonds: 1 undeformed, <= 0 for an inverted bond.
  double MinBondRatio(std::span<const double> y) const;

  std::vector<double> NodeDamage() const;  // 1 - intact weight / total weight
  const std::vector<double>& theta() const { return theta_; }
  const Grain& grain() const { return grain_; }
  const LpsMaterial& material() const { return material_; }
  bool plastic() const { return material_.yield_stress_Pa > 0.0; }
  bool stabilized() const { return material_.stabilization > 0.0; }
  bool porous() const { return material_.crush_pressure_Pa > 0.0 && material_.porosity > 0.0; }
  // Committed plastic volume strain theta^p per node (empty unless porous).
  const std::vector<double>& plastic_dilatation() const { return theta_plastic_; }
  double repulsion_constant() const { return c_short_; }
  // Committed plastic extension per bond (empty when elastic).
  const std::vector<double>& plastic_extension() const { return edp_; }
  std::int64_t bytes_per_bond() const;

 private:
  // Calls f.template operator()<kInverse, kTaper, kPlastic, kFracture, kFinite, kStab>() for this model.
  template <class F>
  void Dispatch(F&& f) const;
  // Pass 1: |Y| per bond, theta_i, and A_i, B_i, A4_i (with the plastic return when plastic).
  void ThetaPass(const double* y, int threads);
  template <bool kInverse, bool kTaper, bool kPlastic, bool kFracture, bool kFinite, bool kStab>
  void ThetaPassT(const double* y, int threads);
  // Pass 2, gather form: force density from the |Y| of pass 1.
  template <bool kInverse, bool kTaper, bool kPlastic, bool kFracture, bool kFinite, bool kStab>
  void ForcePassT(const double* y, double* force, int threads) const;
  void RefreshReversePlastic(int threads);
  double CompactionLimit() const;  // most negative theta^p: every pore closed  // edp_reverse_[b] = e^dp of the bond j->i

  const Grain& grain_;
  LpsMaterial material_;
  double c_short_ = 0.0;       // c_S
  double short_cap_m_ = 0.0;   // 1.35 h
  std::vector<double> theta_;  // [n]
  std::vector<double> ab_;     // [3n] A_i, B_i, A4_i interleaved (gathered together; A4 finite only)
  std::vector<double> alpha_;  // [n] 15 mu / m_i
  std::vector<double> psi0_;   // [n]
  std::vector<double> deformed_length_m_;  // [bonds] |Y| at the last pass 1
  std::vector<double> edp_;          // [bonds] committed e^dp (plastic only)
  std::vector<double> edp_reverse_;  // [bonds] committed e^dp of the bond j->i, so pass 2 reads it in order
  std::vector<std::uint8_t> broken_;   // [bonds] (fracture only)
  // Non-affine stabilisation (stabilised only): K_i^-1 [6n], G_i [n], G_i F_i at the last pass 1 [9n].
  std::vector<double> shape_inverse_, stab_modulus_, stab_gradient_;
  std::vector<double> theta_plastic_, theta_plastic_trial_;  // [n] committed and trial theta^p (porous only)
  // Non-bonded repulsion pairs (CSR, both directions).
  std::vector<std::int64_t> pair_offset_;
  std::vector<std::int32_t> pair_neighbor_;
};

}  // namespace mpdem::calibrate::pd
