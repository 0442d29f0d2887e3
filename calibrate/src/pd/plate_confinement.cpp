#include "mpdem/calibrate/pd/plate_confinement.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "mpdem/engine/error.h"

namespace mpdem::calibrate::pd {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Plates {
  std::array<bool, kPlates> present{};
  std::array<Vec3, kPlates> normal{};
  std::array<double, kPlates> contact_plane{};  // d_a - r_c: the contact plane of an undeformed node
  // Contact radius (docs/design.md §3.4): r_c, or r_c lambda_i with the node's volumetric
  // stretch lambda_i (ContactStretch) when `radius_follows_stretch`.
  const Grain* grain = nullptr;
  double contact_radius_m = 0.0;
  bool radius_follows_stretch = false;
  double stretch_onset = 1.0;  // rho_i = r_c min(1, lambda_i / onset)
};

double Dot(const Vec3& n, const double* y) { return n[0] * y[0] + n[1] * y[1] + n[2] * y[2]; }

// Volumetric stretch of node i's family at y, lambda_i = (1 - theta*_i)^(-1/3) with
// theta*_i = (3/m_i) sum_j w |xi| e*, e* = |xi| (1 - c^3)/3, c = |xi|/|Y| (the finite dilatation of
// docs/design.md §3.2): exactly J^(1/3) for a uniform deformation J, 1 undeformed. When `slope` is
// given it receives, per bond of i, d lambda_i / d|Y| = (1 - theta*)^(-4/3) w |xi| c^4 / m_i.
// All bonds count (a broken bond's e* is bounded by |xi|/3, and nodes under a plate are in
// compression).
double ContactStretch(const Grain& g, const std::vector<double>& y, int i, std::vector<double>* slope) {
  double sum = 0.0;
  if (slope) slope->clear();
  for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
    const int j = g.neighbor[b];
    const double d0 = y[3 * j] - y[3 * i], d1 = y[3 * j + 1] - y[3 * i + 1], d2 = y[3 * j + 2] - y[3 * i + 2];
    const double len = g.bond_length_m[b], c = len / std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
    const double w = g.BondWeight(b) * len;
    sum += w * len * (1.0 - c * c * c) / 3.0;
    if (slope) slope->push_back(w * c * c * c * c);
  }
  const double one_minus = 1.0 - 3.0 * sum / g.weighted_volume[i];
  if (slope) {
    const double factor = std::pow(one_minus, -4.0 / 3.0) / g.weighted_volume[i];
    for (double& s : *slope) s *= factor;
  }
  return std::cbrt(1.0 / one_minus);
}

// Nodes farther than this (in units of r_c) inside an undeformed node's contact plane are not
// tested for contact: they would need lambda_i > 2 (J > 8) to touch.
constexpr double kContactReach = 1.0;

// Offset of node i's contact plane from that of an undeformed node, r_c - rho_i >= 0 with
// rho_i = r_c min(1, lambda_i / onset): the radius shrinks only once the family's volumetric
// stretch falls below the onset (onset 1: from the first compression); 0 for a fixed contact
// radius. `slope` receives d(lambda_i/onset)/d|Y| per bond (zeros above the onset).
double ContactPlaneShift(const Plates& p, const std::vector<double>& y, int i, std::vector<double>* slope) {
  if (!p.radius_follows_stretch) return 0.0;
  const double lambda = ContactStretch(*p.grain, y, i, slope) / p.stretch_onset;
  if (lambda >= 1.0) {
    if (slope) std::fill(slope->begin(), slope->end(), 0.0);
    return 0.0;
  }
  if (slope)
    for (double& s : *slope) s /= p.stretch_onset;
  return p.contact_radius_m * (1.0 - lambda);
}

// Puts nodes that crossed a plate back on it and stops their outward normal velocity. Cyclic
// projections onto the half-spaces converge where two or three plates meet. The contact radius
// of each node is taken at the positions before the projection.
void ProjectOnPlates(const Plates& p, std::vector<double>& y, std::vector<double>* v) {
  const int n = static_cast<int>(y.size() / 3);
  std::vector<double> shift(n, 0.0);
  for (int i = 0; i < n; ++i) {
    bool near = false;
    for (int a = 0; a < kPlates; ++a)
      near = near || (p.present[a] && Dot(p.normal[a], &y[3 * i]) - p.contact_plane[a] > -kContactReach * p.contact_radius_m);
    if (near) shift[i] = ContactPlaneShift(p, y, i, nullptr);
  }
  for (int i = 0; i < n; ++i) {
    double* yi = &y[3 * i];
    for (int sweep = 0; sweep < 20; ++sweep) {
      bool moved = false;
      for (int a = 0; a < kPlates; ++a) {
        if (!p.present[a]) continue;
        const double gap = Dot(p.normal[a], yi) - p.contact_plane[a] - shift[i];
        if (gap <= 0.0) continue;
        for (int c = 0; c < 3; ++c) yi[c] -= gap * p.normal[a][c];
        if (v) {
          double* vi = &(*v)[3 * i];
          const double vn = Dot(p.normal[a], vi);
          if (vn > 0.0)
            for (int c = 0; c < 3; ++c) vi[c] -= vn * p.normal[a][c];
        }
        moved = true;
      }
      if (!moved) break;
    }
  }
}

// One-sided penalty of the plates on the force density. Node i overlaps plate a by
// g = n_a . y_i - (d_a - rho_i), rho_i its contact radius (r_c, or r_c lambda_i); the energy is
// sum V_i k_w g^2 / 2 over overlaps, and the force density its gradient: -k_w g (n_a + d rho_i/d y_i)
// on i and -(V_i/V_j) k_w g d rho_i/d y_j on the nodes j of i's family, with
// d rho_i / d y_j = r_c (d lambda_i/d|Y|) M_ij (M_ij = Y/|Y|) and d rho_i/d y_i = -sum_j of them.
// Returns each plate's force, sum_i V_i k_w g (N, positive in compression; -dE/dd_a), and puts
// the penalty energy in *energy_J; *contact (optional, n x 12) marks the overlapping pairs (i, a).
std::array<double, kPlates> AddPlatePenalty(const Plates& p, const Grain& g, const std::vector<double>& y,
                                            double stiffness, std::vector<double>& force, double* energy_J,
                                            std::vector<char>* contact = nullptr) {
  std::array<double, kPlates> reaction{};
  double energy = 0.0;
  if (contact) contact->assign(static_cast<std::size_t>(g.nodes) * kPlates, 0);
  std::vector<double> slope;
  for (int i = 0; i < g.nodes; ++i) {
    const double* yi = &y[3 * i];
    double nearest = -1e300;
    for (int a = 0; a < kPlates; ++a)
      if (p.present[a]) nearest = std::max(nearest, Dot(p.normal[a], yi) - p.contact_plane[a]);
    if (nearest <= (p.radius_follows_stretch ? -kContactReach * p.contact_radius_m : 0.0)) continue;
    const double shift = ContactPlaneShift(p, y, i, &slope);
    for (int a = 0; a < kPlates; ++a) {
      if (!p.present[a]) continue;
      const double over = Dot(p.normal[a], yi) - p.contact_plane[a] - shift;
      if (over <= 0.0) continue;
      if (contact) (*contact)[static_cast<std::size_t>(i) * kPlates + a] = 1;
      const double kg = stiffness * over;
      for (int c = 0; c < 3; ++c) force[3 * i + c] -= kg * p.normal[a][c];
      reaction[a] += g.volume_m3[i] * stiffness * over;
      energy += 0.5 * g.volume_m3[i] * stiffness * over * over;
      if (!p.radius_follows_stretch) continue;
      // rho_i = r_c lambda_i: its gradient moves i's neighbours too (shift = r_c - rho_i).
      for (std::int64_t b = g.offset[i]; b < g.offset[i + 1]; ++b) {
        const int j = g.neighbor[b];
        double m[3] = {y[3 * j] - yi[0], y[3 * j + 1] - yi[1], y[3 * j + 2] - yi[2]};
        const double len = std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
        const double s = kg * p.contact_radius_m * slope[b - g.offset[i]] / len;  // k_w g d rho/d|Y| / |Y|
        for (int c = 0; c < 3; ++c) {
          force[3 * j + c] -= s * m[c] * g.volume_m3[i] / g.volume_m3[j];
          force[3 * i + c] += s * m[c];
        }
      }
    }
  }
  if (energy_J) *energy_J = energy;
  return reaction;
}

// Symmetric 3x3 per node, stored (xx, yy, zz, xy, xz, yz).
using Sym3 = std::array<double, 6>;

inline void Apply(const Sym3& m, const double* v, double* out) {
  out[0] = m[0] * v[0] + m[3] * v[1] + m[4] * v[2];
  out[1] = m[3] * v[0] + m[1] * v[1] + m[5] * v[2];
  out[2] = m[4] * v[0] + m[5] * v[1] + m[2] * v[2];
}

Sym3 Inverse(const Sym3& m) {
  const double c00 = m[1] * m[2] - m[5] * m[5], c01 = m[4] * m[5] - m[3] * m[2], c02 = m[3] * m[5] - m[4] * m[1];
  const double det = m[0] * c00 + m[3] * c01 + m[4] * c02;
  MPDEM_ASSERT(det > 0.0, "relaxation mass must be positive definite");
  return {c00 / det, (m[0] * m[2] - m[4] * m[4]) / det, (m[0] * m[1] - m[3] * m[3]) / det,
          c01 / det, c02 / det, (m[3] * m[4] - m[0] * m[5]) / det};
}

// a = G f - G Q (Q^T G Q)^-1 Q^T G f with f = V F and G = Lambda^-1 / V (3x3 per node): the
// acceleration keeps no rigid-mode component (docs/design.md §3.4). Works on the force density
// in place.
// Only the translations that no plate resists are removed (`free_translation`, an orthonormal
// basis of the complement of the present plates' normals): a translation along a plate normal
// is how the grain finds the balance of opposite plates, and removing it fights the contact.
void RemoveRigidModes(const Grain& g, const std::vector<double>& y, const std::vector<Sym3>& inv_mass,
                      const std::vector<Eigen::Vector3d>& free_translation, std::vector<double>& force) {
  const int modes = 3 + static_cast<int>(free_translation.size());
  Eigen::MatrixXd qgq = Eigen::MatrixXd::Zero(modes, modes);
  Eigen::VectorXd qgf = Eigen::VectorXd::Zero(modes);
  // Mode columns at node i: rotations w x y_i (3), then translations t_k.
  auto mode = [&](int k, const Eigen::Vector3d& yi) -> Eigen::Vector3d {
    if (k < 3) return Eigen::Vector3d::Unit(k).cross(yi);
    return free_translation[k - 3];
  };
  for (int i = 0; i < g.nodes; ++i) {
    // G_i f_i = Lambda_i^-1 F_i and G_i q = Lambda_i^-1 q / V_i.
    const Eigen::Vector3d yi(y[3 * i], y[3 * i + 1], y[3 * i + 2]);
    double gf[3];
    Apply(inv_mass[i], &force[3 * i], gf);
    Eigen::Vector3d q[6], gq[6];
    for (int k = 0; k < modes; ++k) {
      q[k] = mode(k, yi);
      Apply(inv_mass[i], q[k].data(), gq[k].data());
      gq[k] /= g.volume_m3[i];
    }
    for (int k = 0; k < modes; ++k) {
      qgf[k] += q[k][0] * gf[0] + q[k][1] * gf[1] + q[k][2] * gf[2];
      for (int l = 0; l < modes; ++l) qgq(k, l) += q[k].dot(gq[l]);
    }
  }
  const Eigen::VectorXd mu = qgq.fullPivLu().solve(qgf);
  for (int i = 0; i < g.nodes; ++i) {
    const Eigen::Vector3d yi(y[3 * i], y[3 * i + 1], y[3 * i + 2]);
    Eigen::Vector3d correction = Eigen::Vector3d::Zero();
    for (int k = 0; k < modes; ++k) correction += mu[k] * mode(k, yi);
    for (int c = 0; c < 3; ++c) force[3 * i + c] -= correction[c] / g.volume_m3[i];
  }
}

struct GrainState {
  double volume_m3 = 0.0;
  double mean_pressure_Pa = 0.0;
};

// Volume sum_i V_i J_i (J_i = (1 + theta_i/3)^3, exact for a uniform stretch) and the mean
// pressure of the grain from the virial of the plate forces, p = sum_a F_a (d_a - n_a . ybar) / (3 V):
// the volume average of -tr(sigma)/3 for any material inside (the forces act on the grain's
// surface at the plate planes d_a; ybar is the volume-weighted centre).
GrainState MeanPressure(const Grain& g, const std::vector<double>& theta, const std::vector<double>& y,
                        const Plates& p, const std::array<double, kPlates>& d,
                        const std::array<double, kPlates>& reaction) {
  GrainState st;
  double c[3] = {0.0, 0.0, 0.0}, v0 = 0.0;
  for (int i = 0; i < g.nodes; ++i) {
    const double j = 1.0 + theta[i] / 3.0;
    st.volume_m3 += g.volume_m3[i] * j * j * j;
    v0 += g.volume_m3[i];
    for (int k = 0; k < 3; ++k) c[k] += g.volume_m3[i] * y[3 * i + k];
  }
  for (double& ck : c) ck /= v0;
  double virial = 0.0;
  for (int a = 0; a < kPlates; ++a)
    if (p.present[a]) virial += reaction[a] * (d[a] - Dot(p.normal[a], c));
  st.mean_pressure_Pa = virial / (3.0 * st.volume_m3);
  return st;
}

}  // namespace

std::string ToString(StepSolver solver) { return solver == StepSolver::kNewton ? "newton" : "adr"; }

std::optional<std::string> PlateRunOptions::Validate() const {
  std::ostringstream m;
  if (!(max_strain > 0.0) || !(max_strain < 0.9))
    m << "max_strain: " << max_strain << " must be in (0, 0.9)";
  else if (steps < 1)
    m << "steps: " << steps << " must be >= 1";
  else if (!(tolerance > 0.0) || !(tolerance < 1.0))
    m << "tolerance: " << tolerance << " must be in (0, 1)";
  else if (max_iterations < 1)
    m << "max_iterations: " << max_iterations << " must be >= 1";
  else if (!(contact_radius_stretch_onset > 0.5) || !(contact_radius_stretch_onset <= 1.0))
    m << "contact_radius_stretch_onset: " << contact_radius_stretch_onset << " must be in (0.5, 1]";
  else if (!(pressure_cap_Pa > 0.0))
    m << "pressure_cap_Pa: " << pressure_cap_Pa << " must be > 0";
  else if (loading.max_rate() * max_strain >= 0.9)
    m << "max_strain: " << max_strain << " moves the fastest plate of case " << loading.name << " (rate "
      << loading.max_rate() << ") by " << loading.max_rate() * max_strain
      << " R; plates must stay outside 0.1 R of the centre (max_strain x rate < 0.9)";
  else if (auto why = UnloadProblem())
    m << *why;
  else
    return std::nullopt;
  return m.str();
}

std::optional<std::string> PlateRunOptions::UnloadProblem() const {
  if (!unload) return std::nullopt;
  const auto& normals = PlateNormals();
  for (int a = 0; a < kPlates; ++a) {
    if (!loading.present[a] || !(loading.rate[a] > 0.0)) continue;
    bool opposed = false;
    for (int b = 0; b < kPlates; ++b) {
      const Vec3& na = normals[a];
      const Vec3& nb = normals[b];
      if (loading.present[b] && na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2] < -1e-9) opposed = true;
    }
    if (!opposed)
      return "unload: case " + loading.name + " moves plate " + std::to_string(a) +
             " but no present plate opposes it: the grain is pushed away, no plate touches it, and "
             "there is nothing to unload";
  }
  return std::nullopt;
}

// Edge a from the inradius r = (a/2) sqrt(5/2 + 11 sqrt5 / 10); V = (15 + 7 sqrt5)/4 a^3 and a
// face (1/4) sqrt(25 + 10 sqrt5) a^2.
double DodecahedronVolume(double r) {
  const double s5 = std::sqrt(5.0);
  const double a = 2.0 * r / std::sqrt(2.5 + 1.1 * s5);
  return (15.0 + 7.0 * s5) / 4.0 * a * a * a;
}

double DodecahedronFaceArea(double r) {
  const double s5 = std::sqrt(5.0);
  const double a = 2.0 * r / std::sqrt(2.5 + 1.1 * s5);
  return 0.25 * std::sqrt(25.0 + 10.0 * s5) * a * a;
}

double UniformCompressionPressure(const Grain& g, const LpsMaterial& material, double volume_ratio, int steps,
                                  int threads) {
  MPDEM_ASSERT(volume_ratio > 0.0 && steps >= 1, "volume ratio must be > 0 and steps >= 1");
  LpsKernel kernel(g, material);
  double v0 = 0.0;
  for (double v : g.volume_m3) v0 += v;
  auto scaled = [&](double lambda) {
    std::vector<double> y(g.position_m);
    for (double& c : y) c *= lambda;
    return y;
  };
  const double target = std::cbrt(volume_ratio);
  for (int s = 1; s <= steps; ++s) {
    const std::vector<double> y = scaled(1.0 + (target - 1.0) * s / steps);
    kernel.BuildShortRangePairs(y, 2.0 * g.spacing_m);
    kernel.CommitPlastic(y, threads);  // runs pass 1 at y itself (through Energies)
  }
  const double h = 1e-4 * std::abs(1.0 - target) + 1e-7;
  auto energy = [&](double lambda) {
    const LpsEnergies e = kernel.Energies(scaled(lambda), threads);
    return e.strain_J + e.repulsion_J + e.dissipation_J;
  };
  const double dv = v0 * (std::pow(target + h, 3) - std::pow(target - h, 3));
  return -(energy(target + h) - energy(target - h)) / dv;
}

double NetRotationDeg(const Grain& g, const std::vector<double>& y) {
  Eigen::Vector3d xbar = Eigen::Vector3d::Zero(), ybar = Eigen::Vector3d::Zero();
  double vsum = 0.0;
  for (int i = 0; i < g.nodes; ++i) {
    const double v = g.volume_m3[i];
    for (int c = 0; c < 3; ++c) {
      xbar[c] += v * g.position_m[3 * i + c];
      ybar[c] += v * y[3 * i + c];
    }
    vsum += v;
  }
  xbar /= vsum;
  ybar /= vsum;
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (int i = 0; i < g.nodes; ++i) {
    const Eigen::Vector3d yi(y[3 * i] - ybar[0], y[3 * i + 1] - ybar[1], y[3 * i + 2] - ybar[2]);
    const Eigen::Vector3d xi(g.position_m[3 * i] - xbar[0], g.position_m[3 * i + 1] - xbar[1],
                             g.position_m[3 * i + 2] - xbar[2]);
    h += g.volume_m3[i] * yi * xi.transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2, 2) = -1;
  const Eigen::Matrix3d rot = svd.matrixU() * d * svd.matrixV().transpose();
  const double c = std::clamp(0.5 * (rot.trace() - 1.0), -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

PlateRunResult RunPlateConfinement(const Grain& g, const LpsMaterial& material,
                                   const PlateRunOptions& o, const LogSink& log) {
  auto say = [&](const std::string& level, const std::string& msg) {
    if (log) log(level, msg);
  };
  const int n = g.nodes;
  const double R = g.radius_m;
  const double rc = o.contact_radius_factor * g.spacing_m;
  const auto& normals = PlateNormals();
  LpsKernel kernel(g, material);

  Plates plates;
  plates.grain = &g;
  plates.contact_radius_m = rc;
  plates.radius_follows_stretch = o.contact_radius_follows_stretch;
  plates.stretch_onset = o.contact_radius_stretch_onset;
  PlateRunResult out;
  for (int a = 0; a < kPlates; ++a) {
    plates.present[a] = o.loading.present[a];
    plates.normal[a] = normals[a];
    // First contact with the discrete grain (docs/design.md §3.4): R for shells, else the outermost
    // node plus the contact radius, so no plate carries force at t = 0.
    double reach = -1e300;
    for (int i = 0; i < n; ++i) reach = std::max(reach, Dot(normals[a], &g.position_m[3 * i]));
    out.initial_distance_m[a] = std::max(g.surface_radius_m, reach + rc);
  }

  // Translations no plate resists: complement of the span of the present normals.
  std::vector<Eigen::Vector3d> free_translation;
  {
    std::vector<Eigen::Vector3d> basis;
    for (int a = 0; a < kPlates; ++a) {
      if (!plates.present[a]) continue;
      Eigen::Vector3d v(normals[a][0], normals[a][1], normals[a][2]);
      for (const auto& b : basis) v -= v.dot(b) * b;
      if (v.norm() > 1e-6) basis.push_back(v.normalized());
    }
    for (int k = 0; k < 3 && basis.size() < 3; ++k) {
      Eigen::Vector3d v = Eigen::Vector3d::Unit(k);
      for (const auto& b : basis) v -= v.dot(b) * b;
      if (v.norm() > 1e-6) {
        basis.push_back(v.normalized());
        free_translation.push_back(basis.back());
      }
    }
  }

  // Relaxation masses: the bond part (Gershgorin, isotropic per node) now, plus the penalty for
  // the nodes near a plate (a 3x3 block per node), refreshed every load step.
  const std::vector<double> bond_mass = [&] {
    std::vector<double> m = kernel.StiffnessBound();
    for (double& v : m) v *= 0.25 * o.mass_safety;
    return m;
  }();
  std::vector<Sym3> inv_mass(n);
  const double penalty = o.contact_stiffness_factor * kernel.repulsion_constant() *
                         g.spacing_m * g.spacing_m * g.spacing_m / g.horizon_m;
  // With a contact radius that follows the stretch, a contact's overlap also moves with the
  // node's family: its stiffness row is bounded by k_w (1 + S)^2, S = r_c max_i sum_j
  // d lambda_i/d|Y| (at the reference; the slope falls under compression).
  double contact_coupling = 0.0;
  if (o.contact_radius_follows_stretch) {
    std::vector<double> slope;
    for (int i = 0; i < n; ++i) {
      ContactStretch(g, g.position_m, i, &slope);
      double sum = 0.0;
      for (double s : slope) sum += s;
      contact_coupling = std::max(contact_coupling, rc * sum / o.contact_radius_stretch_onset);
    }
  }
  const double penalty_mass =
      0.25 * o.mass_safety * penalty * (1.0 + contact_coupling) * (1.0 + contact_coupling);

  std::vector<double> y(g.position_m), y_prev(y), y_prev2(y), v(3 * n), force(3 * n),
      accel(3 * n), accel_old(3 * n), y_probe(3 * n), y_base(3 * n), force_probe(3 * n), force_raw(3 * n),
      linear_residual(3 * n), step(3 * n);
  const double travel_per_step = o.max_strain * R / o.steps;
  const double force_floor = 1e-9 * material.bulk_modulus_Pa * g.spacing_m * g.spacing_m;
  std::array<double, kPlates> force_prev{}, d_prev = out.initial_distance_m;
  double work = 0.0, dissipation = 0.0;
  int consecutive_stalls = 0;
  constexpr double kStallResidual = 100.0;
  out.residual_strain.fill(std::numeric_limits<double>::quiet_NaN());
  double peak_force = 0.0;  // largest plate force so far

  // Solves one load step with the plates at d; records it; returns false when the grain
  // collapsed (the case ends). `extrapolate`: predict from the last two steps (same direction).
  auto solve_step = [&](const std::array<double, kPlates>& d, int phase, bool extrapolate) -> bool {
    const int s = out.steps + 1;
    for (int a = 0; a < kPlates; ++a) plates.contact_plane[a] = d[a] - rc;
    // Predictor: extrapolate from the last two converged steps, then put penetrating nodes back
    // on their plates, so that a whole increment of contact does not arrive in one iteration.
    if (extrapolate)
      for (int k = 0; k < 3 * n; ++k) y[k] = 2.0 * y_prev[k] - y_prev2[k];
    else
      y = y_prev;
    ProjectOnPlates(plates, y, nullptr);
    kernel.BuildShortRangePairs(y, 2.0 * g.spacing_m);
    // Relaxation masses at `at`: nodes within `reach` of a plate's contact plane carry the
    // penalty mass (along that plate's normal, or isotropically).
    auto set_masses = [&](const std::vector<double>& at, double reach) {
      for (int i = 0; i < n; ++i) {
        Sym3 m{bond_mass[i], bond_mass[i], bond_mass[i], 0.0, 0.0, 0.0};
        for (int a = 0; a < kPlates; ++a) {
          if (!plates.present[a] || Dot(plates.normal[a], &at[3 * i]) <= plates.contact_plane[a] - reach) continue;
          if (!o.anisotropic_contact_mass) {
            for (int c = 0; c < 3; ++c) m[c] += penalty_mass;
            break;
          }
          const Vec3& nv = plates.normal[a];
          m[0] += penalty_mass * nv[0] * nv[0];
          m[1] += penalty_mass * nv[1] * nv[1];
          m[2] += penalty_mass * nv[2] * nv[2];
          m[3] += penalty_mass * nv[0] * nv[1];
          m[4] += penalty_mass * nv[0] * nv[2];
          m[5] += penalty_mass * nv[1] * nv[2];
        }
        inv_mass[i] = Inverse(m);
      }
    };
    // adr: nodes within 2h of a plate may touch it during the step, so the explicit step stays
    // stable; newton (a preconditioner, no stability limit) takes the nodes in contact at each
    // accepted point.
    set_masses(y, o.solver == StepSolver::kAdr ? 2.0 * g.spacing_m : 0.0);
    std::array<double, kPlates> reaction{};
    double residual = 1e300;
    bool converged = false, stalled = false, inverted = false;
    std::int64_t it = 0, evaluations = 0;
    // Force density at `at` with the plate penalty, the free rigid modes removed; the plate
    // reactions go to *rxn. Returns the residual ||V F|| / force scale.
    // `raw` (optional) receives the force before the rigid modes are removed.
    // `contact` (optional) receives the overlapping node-plate pairs.
    auto evaluate = [&](const std::vector<double>& at, std::vector<double>& f, std::array<double, kPlates>& rxn,
                        std::vector<double>* raw = nullptr, std::vector<char>* contact = nullptr) {
      kernel.ComputeForce(at, f, o.threads);
      rxn = AddPlatePenalty(plates, g, at, penalty, f, nullptr, contact);
      if (raw) *raw = f;
      if (o.remove_rigid_modes) RemoveRigidModes(g, at, inv_mass, free_translation, f);
      ++evaluations;
      double norm2 = 0.0, scale = force_floor;
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) norm2 += (f[3 * i + c] * g.volume_m3[i]) * (f[3 * i + c] * g.volume_m3[i]);
      for (int a = 0; a < kPlates; ++a)
        if (plates.present[a]) scale = std::max(scale, std::abs(rxn[a]));
      // Unloading towards zero force: the residual is measured against 1% of the largest
      // force of the loading, else the last steps would chase a vanishing scale.
      if (phase == 1) scale = std::max(scale, 0.01 * peak_force);
      return std::sqrt(norm2) / scale;
    };
    // Stalled relaxation (collapse, docs/design.md §3.5), on the clock of force evaluations: no
    // halving of the best residual in 2000 evaluations ends the step as unconverged when some
    // bond is squeezed below 0.3 of its length, or when the residual is still above
    // kStallResidual x tolerance (1% of the plate force: no equilibrium in sight; at n = 12 such
    // triaxial steps sat at 4-8% for 20 000 iterations of adr). A plateau close to the
    // tolerance is slow relaxation (e.g. at the onset of yield: an adr step converged at 3 108
    // iterations after a plateau), so it goes on. Sets `inverted` or `stalled`; true: stop.
    double best_residual = 1e300, best_residual_ago = 1e300, checkpoint_residual = 1e300;
    std::int64_t next_check = 1000;
    auto stop_relaxing = [&](std::int64_t clock) {
      if (residual < best_residual) best_residual = residual;
      if (clock < next_check) return false;
      next_check += 1000;
      // An inverted bond (projected length <= 0) is collapse whatever the relaxation does
      // next (docs/design.md §3.5): end the step here instead of relaxing a crushed grain.
      const double bond_ratio = kernel.MinBondRatio(y);
      if (bond_ratio <= 0.0) return inverted = true;
      if (clock >= 3000 && best_residual > 0.5 * best_residual_ago &&
          (best_residual > kStallResidual * o.tolerance || bond_ratio < 0.3))
        return stalled = true;
      best_residual_ago = checkpoint_residual;
      checkpoint_residual = best_residual;
      return false;
    };

    if (o.solver == StepSolver::kAdr) {
      std::fill(v.begin(), v.end(), 0.0);
      for (; it < o.max_iterations; ++it) {
        residual = evaluate(y, force, reaction);
        if (residual < o.tolerance) {
          converged = true;
          break;
        }
        if (stop_relaxing(it)) break;  // adr: one evaluation per iteration
        for (int i = 0; i < n; ++i) Apply(inv_mass[i], &force[3 * i], &accel[3 * i]);
        // Damping from the Rayleigh quotient of the local diagonal stiffness (Kilic & Madenci):
        // c = 2 sqrt(u^T K u / u^T u), K_kk = -(a_k^n - a_k^{n-1}) / v_k^{n-1/2}.
        double c = 0.0;
        if (it > 0) {
          double num = 0.0, den = 0.0;
          for (int k = 0; k < 3 * n; ++k) {
            const double u = y[k] - g.position_m[k];
            if (v[k] != 0.0) num += u * u * (-(accel[k] - accel_old[k]) / v[k]);
            den += u * u;
          }
          if (den > 0.0 && num > 0.0) c = std::min(2.0, 2.0 * std::sqrt(num / den));
        }
        if (it == 0) {
          for (int k = 0; k < 3 * n; ++k) v[k] = 0.5 * accel[k];
        } else {
          for (int k = 0; k < 3 * n; ++k) v[k] = ((2.0 - c) * v[k] + 2.0 * accel[k]) / (2.0 + c);
        }
        for (int k = 0; k < 3 * n; ++k) y[k] += v[k];
        std::swap(accel, accel_old);
      }
    } else {
      // Inexact Newton-Krylov on the step's incremental energy E(y), whose negative gradient is
      // the nodal force r = V F (docs/design.md §3.5). Each Newton iteration solves K d = r at y
      // by preconditioned linear conjugate gradient, K = -dr/dy the tangent of the trial state
      // (plastic return and contact set included) applied by a forward difference of the force,
      //   K q = -(F(y + eps q) - F(y)) / eps,   max_k |eps q_k| = 1e-6 h,
      // preconditioned by the relaxation masses of the nodes in contact, z = Lambda^-1 F with the
      // free rigid modes removed (Q^T z = 0). The Krylov loop stops once the linear residual is
      // below eta |r| (eta: Eisenstat & Walker, SIAM J. Sci. Comput. 17:16, 1996, choice 2), at
      // non-positive curvature, or after kMaxKrylov iterations (a truncated Newton step: at a
      // change of the contact set the tangent is a poor model beyond a few iterations); then a
      // line search along d from alpha = 1. Iterations count the Krylov iterations (one force
      // evaluation each).
      // Contact chatter: a node just off a plate, whose equilibrium is at (or near) zero
      // overlap, has no penalty in the tangent at the iterate, so the Newton step drives it into
      // the plate; the line search then stops at an alpha of ~0.02 where that one overlap
      // dominates the energy, and the next iteration pulls the node out again (at n = 12,
      // triaxial, 1 000 evaluations in one load step for a residual 10x up and down). A pair
      // (i, a) that the line search has found entering contact in kChatterSearches line searches
      // of the load step therefore keeps the plate's stiffness k_w n_a n_a^T in the Krylov
      // operator for the next kHoldSearches line searches while it is off the plate: the model
      // then holds the node near the plate, the line search (on the true forces) decides where
      // it settles, and the converged state is that of the true residual. At n = 12 (20 steps to
      // eps 0.15) 3 to 5 searches give the same cost within 4% over the five default cases,
      // 1 costs more than none (triaxial); holding 8, 20 or 40 searches within 7%.
      constexpr int kMaxKrylov = 20;
      constexpr int kChatterSearches = 4, kHoldSearches = 20;
      std::vector<char> contact_iterate, contact_trial;  // overlapping pairs (i, a), n x 12
      std::vector<std::uint8_t> entered(static_cast<std::size_t>(n) * kPlates, 0);  // line searches
      std::vector<char> entered_now(entered.size(), 0);
      std::vector<std::uint8_t> held_searches(entered.size(), 0);
      std::vector<std::pair<int, int>> held;  // pairs off the plate with the plate's stiffness
      constexpr double kSlopeRatio = 0.5;
      constexpr int kMaxSecantSteps = 4;
      std::vector<double>& z = accel;      // preconditioned residual
      std::vector<double>& q = accel_old;  // CG direction
      std::vector<double>& d = v;          // Newton step
      auto weighted_dot = [&](const std::vector<double>& f, const std::vector<double>& w) {  // sum_i V_i f_i . w_i
        double sum = 0.0;
        for (int i = 0; i < n; ++i)
          sum += g.volume_m3[i] * (f[3 * i] * w[3 * i] + f[3 * i + 1] * w[3 * i + 1] + f[3 * i + 2] * w[3 * i + 2]);
        return sum;
      };
      auto nodal_norm = [&](const std::vector<double>& f) {  // |V F|, the residual's norm
        double sum = 0.0;
        for (int i = 0; i < n; ++i)
          for (int c = 0; c < 3; ++c) sum += (g.volume_m3[i] * f[3 * i + c]) * (g.volume_m3[i] * f[3 * i + c]);
        return std::sqrt(sum);
      };
      auto precondition = [&](const std::vector<double>& f, std::vector<double>& out) {
        for (int i = 0; i < n; ++i) Apply(inv_mass[i], &f[3 * i], &out[3 * i]);
      };
      // Line search along d from y for the zero of the slope s(alpha) = r(y + alpha d).d: a
      // first trial at alpha = 1, then secant steps through the last two points while
      // |s(alpha)| > kSlopeRatio s(0) (e.g. a plate contact switching on inside the interval),
      // each within a factor 4 of the present alpha, and no node moving more than kMaxMove h
      // (a step along a soft mode can otherwise carry the lattice into an inverted state, as in
      // a confined plastic grain at n = 28: bond ratio -4.3 after one step). Leaves y, the force
      // and the residual at the accepted point.
      constexpr double kMaxMove = 0.25;
      auto line_search = [&](double s0) {
        y_base = y;
        double d_max2 = 0.0;
        for (int i = 0; i < n; ++i)
          d_max2 = std::max(d_max2, d[3 * i] * d[3 * i] + d[3 * i + 1] * d[3 * i + 1] + d[3 * i + 2] * d[3 * i + 2]);
        const double alpha_max = d_max2 > 0.0 ? kMaxMove * g.spacing_m / std::sqrt(d_max2) : 1.0;
        double alpha = std::min(1.0, alpha_max), a_prev = 0.0, s_prev = s0;
        for (int trial = 0;; ++trial) {
          for (int k = 0; k < 3 * n; ++k) y[k] = y_base[k] + alpha * d[k];
          set_masses(y, 0.0);
          residual = evaluate(y, force, reaction, &force_raw, &contact_trial);
          for (std::size_t k = 0; k < contact_trial.size(); ++k)
            if (contact_trial[k] && !contact_iterate[k]) entered_now[k] = 1;
          const double s_alpha = weighted_dot(force, d);
          if (std::abs(s_alpha) <= kSlopeRatio * s0 || trial == kMaxSecantSteps || s_alpha == s_prev) return;
          // No positive curvature between the points: go twice as far while descending, else back.
          const double curvature = (s_prev - s_alpha) / (alpha - a_prev);
          const double next = curvature > 0.0 ? alpha + s_alpha / curvature : (s_alpha > 0.0 ? 2.0 * alpha : 0.5 * alpha);
          a_prev = alpha;
          s_prev = s_alpha;
          alpha = std::min(std::clamp(next, 0.25 * a_prev, 4.0 * a_prev), alpha_max);
          if (alpha == a_prev) return;  // at the step-length limit
        }
      };
      residual = evaluate(y, force, reaction, &force_raw, &contact_trial);
      double eta = 0.5, residual_before = residual;
      for (int newton = 0; it < o.max_iterations; ++newton) {
        if (residual < o.tolerance) {
          converged = true;
          break;
        }
        if (stop_relaxing(evaluations)) break;
        if (newton > 0) {  // Eisenstat-Walker choice 2 (gamma 0.9, exponent 2) with their safeguard
          const double reduction = residual / residual_before;
          const double safeguard = 0.9 * eta * eta;
          eta = 0.9 * reduction * reduction;
          if (safeguard > 0.1) eta = std::max(eta, safeguard);
          // No tighter than the tolerance needs, no looser than 0.5.
          eta = std::clamp(eta, std::min(0.5, 0.5 * o.tolerance / residual), 0.5);
        }
        residual_before = residual;
        contact_iterate = contact_trial;  // of the last evaluation: the iterate
        held.clear();
        for (int i = 0; i < n; ++i)
          for (int a = 0; a < kPlates; ++a) {
            const std::size_t k = static_cast<std::size_t>(i) * kPlates + a;
            if (entered[k] >= kChatterSearches && !contact_iterate[k]) held.emplace_back(i, a);
          }
        linear_residual = force;
        std::fill(d.begin(), d.end(), 0.0);
        precondition(linear_residual, z);
        q = z;
        double rz = weighted_dot(linear_residual, z);
        const double target = eta * nodal_norm(linear_residual);
        for (int j = 0; j < kMaxKrylov && it < o.max_iterations; ++j) {
          double q_max = 0.0;
          for (double c : q) q_max = std::max(q_max, std::abs(c));
          if (!(q_max > 0.0)) break;
          const double eps = 1e-6 * g.spacing_m / q_max;
          for (int k = 0; k < 3 * n; ++k) y_probe[k] = y[k] + eps * q[k];
          std::vector<double>& kq = force_probe;
          kernel.ComputeForce(y_probe, kq, o.threads);
          AddPlatePenalty(plates, g, y_probe, penalty, kq, nullptr);
          ++evaluations;
          ++it;
          for (int k = 0; k < 3 * n; ++k) kq[k] = -(kq[k] - force_raw[k]) / eps;
          for (const auto& [i, a] : held) {
            const Vec3& nv = plates.normal[a];
            const double nq = Dot(nv, &q[3 * i]);
            for (int c = 0; c < 3; ++c) kq[3 * i + c] += penalty * nq * nv[c];
          }
          const double qkq = weighted_dot(kq, q);
          if (!(qkq > 0.0)) {
            if (j == 0) d = q;  // the preconditioned force, scaled by the line search
            break;
          }
          const double a = rz / qkq;
          for (int k = 0; k < 3 * n; ++k) {
            d[k] += a * q[k];
            linear_residual[k] -= a * kq[k];
          }
          if (o.remove_rigid_modes) RemoveRigidModes(g, y, inv_mass, free_translation, linear_residual);
          if (nodal_norm(linear_residual) <= target) break;
          precondition(linear_residual, z);
          const double rz_next = weighted_dot(linear_residual, z);
          for (int k = 0; k < 3 * n; ++k) q[k] = z[k] + rz_next / rz * q[k];
          rz = rz_next;
        }
        double s0 = weighted_dot(force, d);
        if (!(s0 > 0.0)) {  // not a descent direction: along the preconditioned force instead
          precondition(force, d);
          s0 = weighted_dot(force, d);
        }
        std::fill(entered_now.begin(), entered_now.end(), 0);
        line_search(s0);
        // Count the entries; a held pair is released after kHoldSearches line searches (and may
        // be caught again): held for the rest of a long step (the first step of ratio:0 at
        // n = 12 takes 180 Newton iterations), pairs whose state has changed starve the step
        // (19 000 evaluations).
        for (std::size_t k = 0; k < entered.size(); ++k) {
          if (entered_now[k] && entered[k] < 255) ++entered[k];
          if (entered[k] >= kChatterSearches && ++held_searches[k] >= kHoldSearches) entered[k] = held_searches[k] = 0;
        }
      }
    }

    // Step bookkeeping.
    const double ratio = kernel.MinBondRatio(y);
    // Collapse: a crushed bond, an unconverged step with a bond below 0.3, or a second
    // stalled step in a row (the relaxation finds no equilibrium any more).
    consecutive_stalls = stalled ? consecutive_stalls + 1 : 0;
    const bool collapsed = inverted || ratio < o.collapse_bond_ratio || (!converged && ratio < 0.3) ||
                           consecutive_stalls >= 2;
    const LpsEnergies energies = kernel.Energies(y, o.threads);
    double penalty_energy = 0.0;
    AddPlatePenalty(plates, g, y, penalty, force, &penalty_energy);
    // Work of the plates on the grain: trapezoidal force times inward travel of the step.
    double step_work = 0.0;
    for (int a = 0; a < kPlates; ++a)
      if (plates.present[a]) step_work += 0.5 * (force_prev[a] + reaction[a]) * (d_prev[a] - d[a]);
    // Plastic state is committed only at converged steps (docs/design.md §3.3); an unconverged or
    // collapsed step reports its trial dissipation without committing it, so that the next
    // commit (from the last committed state) counts that increment once.
    const bool commit = converged && !collapsed;
    const double step_dissipation = commit ? kernel.CommitPlastic(y, o.threads) : 0.0;
    work += step_work;
    dissipation += step_dissipation;
    force_prev = reaction;
    d_prev = d;
    for (int a = 0; a < kPlates; ++a)
      if (plates.present[a]) peak_force = std::max(peak_force, reaction[a]);

    const auto damage = kernel.NodeDamage();
    double damaged = 0.0, vol = 0.0;
    for (int i = 0; i < n; ++i) {
      damaged += damage[i] * g.volume_m3[i];
      vol += g.volume_m3[i];
    }
    double penetration = -1e300;
    for (int i = 0; i < n; ++i)
      for (int a = 0; a < kPlates; ++a)
        if (plates.present[a])
          penetration = std::max(penetration, Dot(plates.normal[a], &y[3 * i]) - plates.contact_plane[a]);
    out.max_penetration_m = std::max(out.max_penetration_m == 0.0 ? -1e300 : out.max_penetration_m, penetration);
    const GrainState state = MeanPressure(g, kernel.theta(), y, plates, d, reaction);

    for (int a = 0; a < kPlates; ++a) {
      out.plate_distance_m.push_back(R - (out.initial_distance_m[a] - d[a]));
      out.plate_force_N.push_back(plates.present[a] ? reaction[a] : 0.0);
    }
    double strain = 0.0;  // largest plate travel / R
    for (int a = 0; a < kPlates; ++a)
      if (plates.present[a]) strain = std::max(strain, (out.initial_distance_m[a] - d[a]) / R);
    out.strain.push_back(strain);
    out.phase.push_back(phase);
    out.mean_pressure_Pa.push_back(state.mean_pressure_Pa);
    out.grain_volume_m3.push_back(state.volume_m3);
    // Node-node repulsion is internal to the grain: it counts as strain energy.
    out.strain_energy_J.push_back(energies.strain_J + energies.repulsion_J);
    out.plastic_dissipation_J.push_back(commit ? dissipation : dissipation + energies.dissipation_J);
    out.contact_energy_J.push_back(penalty_energy);
    out.external_work_J.push_back(work);
    out.iterations.push_back(it);
    out.force_evaluations.push_back(evaluations);
    out.residual.push_back(residual);
    out.damage_fraction.push_back(damaged / vol);
    out.rotation_deg.push_back(NetRotationDeg(g, y));
    out.min_bond_ratio.push_back(ratio);
    out.converged.push_back(converged);
    out.valid.push_back(converged && !collapsed);
    out.steps = s;
    {
      std::ostringstream m;
      m << (phase == 0 ? "load" : "unload") << " step " << s << " strain " << strain << ": " << it
        << " iterations, " << evaluations << " force evaluations, residual " << residual << ", max plate force "
        << *std::max_element(reaction.begin(), reaction.end()) << " N, mean pressure "
        << state.mean_pressure_Pa << " Pa, rotation " << out.rotation_deg.back() << " deg";
      say("info", m.str());
    }
    if (!converged) {
      ++out.unconverged_steps;
      std::ostringstream m;
      m << "step " << s << " (strain " << strain << ") did not converge in " << it
        << " iterations" << (stalled ? " (stalled)" : "") << ": residual " << residual << " > tolerance " << o.tolerance;
      say("warning", m.str());
    }
    if (collapsed) {
      double last_valid = 0.0;
      for (int k = s - 2; k >= 0; --k)
        if (out.valid[k]) {
          last_valid = out.strain[k];
          break;
        }
      out.collapsed_at_strain = last_valid;
      std::ostringstream m;
      m << "grain collapsed at step " << s << " (strain " << strain
        << "): smallest bond ratio " << ratio << (converged ? "" : stalled ? ", relaxation stalled" : ", unconverged")
        << "; the case ends at strain " << last_valid;
      say("warning", m.str());
      return false;
    }
    y_prev2 = y_prev;
    y_prev = y;
    return true;
  };

  // Loading: the plates move inward by rate_a * travel per step, up to max_strain or until
  // the mean pressure reaches the cap.
  bool alive = true;
  std::array<double, kPlates> d{};
  for (int s = 1; s <= o.steps && alive; ++s) {
    for (int a = 0; a < kPlates; ++a) d[a] = out.initial_distance_m[a] - o.loading.rate[a] * travel_per_step * s;
    alive = solve_step(d, 0, s >= 2);
    if (alive && out.mean_pressure_Pa.back() >= o.pressure_cap_Pa) {
      out.pressure_cap_at_strain = out.strain.back();
      std::ostringstream m;
      m << "mean pressure " << out.mean_pressure_Pa.back() << " Pa reached the cap " << o.pressure_cap_Pa
        << " Pa at strain " << out.strain.back() << ": loading ends there";
      say("info", m.str());
    }
    if (out.pressure_cap_at_strain) break;
    if (alive) say("progress", std::to_string(static_cast<double>(s) / (o.unload ? 2 * o.steps : o.steps)));
  }
  const int loading_steps = out.steps;

  // Unloading: the moving plates retract at their loading rates; once none of them carries
  // force, plates that did not move (rate 0, e.g. the walls of ratio:0) retract at the
  // largest rate. Each plate's residual strain is where its force reached zero (linear
  // between the steps).
  if (o.unload && alive) {
    auto force_of = [&](int step, int a) { return out.plate_force_N[step * kPlates + a]; };
    const double zero = std::max(force_floor, 1e-6 * peak_force);  // peak_force: of the loading
    std::array<bool, kPlates> released{};
    for (int a = 0; a < kPlates; ++a) released[a] = !plates.present[a] || force_prev[a] <= zero;
    bool walls_move = false;
    const int max_unload_steps = 2 * loading_steps + 2;
    for (int u = 1; u <= max_unload_steps && alive; ++u) {
      bool moving_free = true;
      for (int a = 0; a < kPlates; ++a)
        if (plates.present[a] && o.loading.rate[a] > 0.0 && force_prev[a] > zero) moving_free = false;
      walls_move = walls_move || moving_free;
      for (int a = 0; a < kPlates; ++a) {
        if (!plates.present[a]) continue;
        const double rate = o.loading.rate[a] > 0.0 ? o.loading.rate[a] : (walls_move ? o.loading.max_rate() : 0.0);
        // A plate stops once it is free of force: it does not fly away from the grain.
        if (!released[a]) d[a] += rate * travel_per_step;
      }
      alive = solve_step(d, 1, u >= 2);
      if (!alive) break;
      const int k = out.steps - 1;
      bool all_free = true;
      for (int a = 0; a < kPlates; ++a) {
        if (released[a]) continue;
        const double f = force_of(k, a);
        if (f <= zero) {
          released[a] = true;
          // The force is zero at u1 once the grain has left the plate, so where it reached zero
          // lies between u0 and u1: extrapolate the last two loaded points, clamped to [u0, u1].
          auto u_of = [&](int step) { return out.plate_distance_m[step * kPlates + a]; };
          const double u0 = u_of(k - 1), u1 = u_of(k), f0 = force_of(k - 1, a);
          double at = u1;
          if (k >= 2 && force_of(k - 2, a) > f0 && f0 > zero)
            at = u0 + (u0 - u_of(k - 2)) * f0 / (force_of(k - 2, a) - f0);
          at = std::clamp(at, std::min(u0, u1), std::max(u0, u1));
          out.residual_strain[a] = (R - at) / R;
        } else {
          all_free = false;
        }
      }
      say("progress", std::to_string(std::min(1.0, 0.5 + 0.5 * u / static_cast<double>(loading_steps))));
      if (all_free) {
        out.unloaded = true;
        break;
      }
    }
    if (alive && !out.unloaded)
      say("warning", "unloading ended after " + std::to_string(out.steps - loading_steps) +
                         " steps with plates still carrying force");
  }

  // Energy balance and headline figures over the valid steps.
  int last = -1;
  for (int k = 0; k < out.steps; ++k)
    if (out.valid[k]) last = k;
  if (last >= 0 && out.external_work_J[last] > 0.0)
    out.energy_balance_error = (out.external_work_J[last] - out.strain_energy_J[last] -
                                out.plastic_dissipation_J[last] - out.contact_energy_J[last]) /
                               out.external_work_J[last];
  for (int k = 0; k < out.steps; ++k) {
    out.max_rotation_deg = std::max(out.max_rotation_deg, out.rotation_deg[k]);
    if (out.valid[k])
      for (int a = 0; a < kPlates; ++a) out.max_force_N = std::max(out.max_force_N, out.plate_force_N[k * kPlates + a]);
  }
  out.position_m = y;
  out.displacement_m.resize(3 * n);
  for (int k = 0; k < 3 * n; ++k) out.displacement_m[k] = y[k] - g.position_m[k];
  out.damage = kernel.NodeDamage();
  kernel.ComputeForce(y, force, o.threads);  // refresh theta at the final positions
  out.dilatation = kernel.theta();
  return out;
}

}  // namespace mpdem::calibrate::pd
