// Quasi-static squeeze of one PD grain between up to 12 rigid frictionless plates
// (docs/design.md §3.4-3.6).
//
// Contact is a stiff one-sided penalty on the gap to the plane n_a . y = d_a - r_c (a kinematic
// constraint, projecting nodes back every iteration, makes the relaxation chatter without
// converging). The predictor still puts penetrating nodes back on the plates. Each load step is
// solved from a predictor by one of two solvers (docs/design.md §3.5):
//   newton  inexact Newton-Krylov on the step's incremental energy (strain, repulsion, trial
//           dissipation, plate penalty), whose negative gradient the force is while the plastic
//           state is committed only at converged steps: preconditioned linear conjugate
//           gradient on the tangent (a forward difference of the force), then a line search;
//   adr     adaptive dynamic relaxation (Kilic & Madenci, Theor. Appl. Fract. Mech. 53:194, 2010).
// Both use the relaxation masses Lambda_i as preconditioner and remove the grain's free rigid
// translation and rotation from the preconditioned force, weighted by them (docs/design.md §3.4):
//   a = G f - G Q (Q^T G Q)^-1 Q^T G f,  G = blockdiag(Lambda_i^-1 / V_i), Q the six rigid modes.
// A step whose residual stops falling (no halving in 2000 force evaluations) while far from the
// tolerance or with crushed bonds ends early as unconverged ("stalled"); two stalled steps in a
// row, a crushed bond, or an unconverged step with bonds below 0.3 of their length is collapse.
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mpdem/calibrate/pd/lps.h"
#include "mpdem/calibrate/plates.h"

namespace mpdem::calibrate::pd {

// The load step solver (above).
enum class StepSolver { kNewton, kAdr };
std::string ToString(StepSolver solver);

struct PlateRunOptions {
  LoadingCase loading;
  StepSolver solver = StepSolver::kNewton;
  double max_strain = 0.3;           // plate travel / R for rate 1 at the last step
  int steps = 40;
  // |residual force| / plate-force scale. 1e-5: at 1e-4 a confined plastic grain (n = 10,
  // triaxial) ends its steps with plate forces 1.1% apart between the two solvers (a soft
  // non-affine mode); at 1e-5 they agree to 5e-5, for 6% more Newton force evaluations.
  double tolerance = 1e-5;
  // Solver iterations per load step (newton: Krylov iterations; adr: relaxation iterations;
  // one force evaluation each). 50 000: with adr at n = 24 the first step of ratio:0
  // converged at 20 241 iterations (the residual falls late and fast); steps that find no
  // equilibrium end earlier by the stall rule.
  int max_iterations = 50000;
  double contact_radius_factor = 0.5;  // r_c = factor * h
  // The contact radius of node i is r_c lambda_i, lambda_i = J_i^(1/3) of its family (the
  // half-spacing of material between the node and the plate is compressed with the node), instead
  // of r_c fixed (docs/design.md §3.4). With the onset below, the default: a fixed radius
  // squeezes the node set of a confined grain into a cell h/2 smaller than the plates' (the
  // confined force 1.2-1.6 p(V) A at n = 12, data/pd/README.md).
  bool contact_radius_follows_stretch = true;
  // With contact_radius_follows_stretch: rho_i = r_c min(1, lambda_i / onset), the radius shrinks
  // only once the family's volumetric stretch lambda_i = J_i^(1/3) falls below the onset, so the
  // first (Hertz) contact keeps r_c (0.97: as the fixed radius to eps 0.04 at n = 10). 1: from
  // the first compression.
  double contact_radius_stretch_onset = 0.97;
  // Plate penalty k_w = factor * c_S h^3 / delta (c_S = 270 k/(pi delta^4)); the factor 1 of
  // the node-node repulsion is far too soft for the plates (docs/design.md §3.4). Tests check
  // that 10x stiffer changes the plate forces by < 2%.
  double contact_stiffness_factor = 1000.0;
  double mass_safety = 1.0;          // Lambda = safety * Gershgorin bound / 4
  // Penalty part of the relaxation mass only along the plate normals (Lambda_i = m_i I +
  // m_w sum_a n_a n_a^T) instead of isotropic: the penalty is ~100x the bond stiffness, and an
  // isotropic mass made the surface nodes crawl tangentially.
  bool anisotropic_contact_mass = true;
  bool remove_rigid_modes = true;
  double collapse_bond_ratio = 0.1;  // a bond shorter than this (projected) marks collapse
  // Loading ends when the grain's mean pressure (virial of the plate forces) reaches this: a
  // confined grain has nowhere to flow, and beyond some fifteen times the yield stress the
  // curves say nothing more about the contact law.
  double pressure_cap_Pa = 3e9;
  // After loading, retract the plates until none carries force (the unloading branch).
  bool unload = false;
  int threads = 1;

  // Needs `loading` set. Empty when valid, else "field: value ... why".
  std::optional<std::string> Validate() const;
  // Why `unload` cannot work for this loading case (a moving plate that nothing opposes).
  std::optional<std::string> UnloadProblem() const;
};

struct PlateRunResult {
  int steps = 0;                         // rows recorded (<= options.steps)
  std::array<double, kPlates> initial_distance_m{};  // d_a(0): first contact
  // Per step, row-major [steps x 12]; distance is R - (d_a(0) - d_a) (R at first contact).
  std::vector<double> plate_distance_m, plate_force_N;
  std::vector<double> strain_energy_J, plastic_dissipation_J, contact_energy_J, external_work_J;
  std::vector<double> residual, damage_fraction, rotation_deg, min_bond_ratio, strain;
  std::vector<double> mean_pressure_Pa, grain_volume_m3;  // virial pressure, sum V_i J_i
  std::vector<int> phase;                                 // 0 loading, 1 unloading
  std::vector<std::int64_t> iterations;         // solver iterations per step
  std::vector<std::int64_t> force_evaluations;  // force evaluations per step (the cost)
  std::vector<bool> converged, valid;
  int unconverged_steps = 0;
  std::optional<double> collapsed_at_strain;  // strain of the last valid step before collapse
  std::optional<double> pressure_cap_at_strain;  // loading ended at the pressure cap there
  bool unloaded = false;                         // unloading reached zero force on every plate
  // Per plate: (R - distance)/R where its force reached zero on unloading (NaN: absent, or
  // never released).
  std::array<double, kPlates> residual_strain{};
  double energy_balance_error = 0.0;          // (W_ext - U - D - U_c)/W_ext at the last valid step
  double max_rotation_deg = 0.0;
  double max_force_N = 0.0;
  double max_penetration_m = 0.0;             // largest n_a . y - (d_a - r_c) after a step
  // Final nodes.
  std::vector<double> position_m, displacement_m, damage, dilatation;
};

// level "info" or "warning" with a message, or "progress" with the fraction of the load
// steps done (as text).
using LogSink = std::function<void(const std::string& level, const std::string& message)>;

PlateRunResult RunPlateConfinement(const Grain& grain, const LpsMaterial& material,
                                   const PlateRunOptions& options, const LogSink& log = {});

// Pressure (Pa) of the grain compressed uniformly, free of plates, to volume_ratio of its
// reference volume: y = lambda x, lambda^3 = volume_ratio, reached in `steps` committed
// increments (the path matters for a porous grain); p = -dU/dV of the incremental energy
// (strain, repulsion and the trial's dissipation) by a central difference. The confined
// grain's plate force is this pressure times the face area (docs/design.md §3.5).
double UniformCompressionPressure(const Grain& grain, const LpsMaterial& material, double volume_ratio,
                                  int steps = 20, int threads = 1);

// Regular dodecahedron of inradius r: volume 5.5503 r^3, face area 1.3876 r^2 (the cell of the
// 12 plates at distance r).
double DodecahedronVolume(double inradius_m);
double DodecahedronFaceArea(double inradius_m);

// Net rigid rotation (degrees) of the deformed node set y relative to the reference, from the
// polar decomposition of sum_i V_i (y_i - ybar)(x_i - xbar)^T.
double NetRotationDeg(const Grain& grain, const std::vector<double>& y);

}  // namespace mpdem::calibrate::pd
