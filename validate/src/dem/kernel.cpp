// DEM kernel: neighbour lists, the three force/update passes, measures. See dem.h for the
// model and the determinism rules.
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "mpdem/engine/error.h"
#include "mpdem/validate/dem.h"

namespace mpdem::validate::dem {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kBlock = 256;  // grains per block of the fixed-order wall sums

struct Vec3 {
  double x, y, z;
};
inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline double Dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 Cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

std::string Bad(const std::string& field, double value, const std::string& why) {
  std::ostringstream s;
  s << field << ": " << value << " " << why;
  return s.str();
}

// Cundall-Strack spring update shared by grain and wall contacts. s is the spring (relative
// tangential displacement of the partner), rotated into the current tangent plane keeping its
// length; returns the tangential force on the first body, |F_t| <= mu F_n.
inline Vec3 CoulombSpring(float* spring, Vec3 n, Vec3 v_t, double dt, double k_t, double mu,
                          double normal_force_N) {
  Vec3 s{spring[0], spring[1], spring[2]};
  const double len0 = std::sqrt(Dot(s, s));
  s = s - Dot(s, n) * n;
  const double len1 = std::sqrt(Dot(s, s));
  if (len1 > 0.0) s = (len0 / len1) * s;
  s = s + dt * v_t;
  Vec3 f = k_t * s;
  const double f_len = std::sqrt(Dot(f, f));
  const double f_max = mu * normal_force_N;
  if (f_len > f_max) {
    f = (f_max / f_len) * f;
    s = (1.0 / k_t) * f;
  }
  spring[0] = static_cast<float>(s.x);
  spring[1] = static_cast<float>(s.y);
  spring[2] = static_cast<float>(s.z);
  return f;
}

}  // namespace

std::string ToString(Friction friction) { return friction == Friction::kCoulomb ? "coulomb" : "drag"; }
std::optional<Friction> FrictionFromString(const std::string& name) {
  if (name == "coulomb") return Friction::kCoulomb;
  if (name == "drag") return Friction::kDrag;
  return std::nullopt;
}

std::optional<std::string> Options::Validate() const {
  if (!(youngs_modulus_Pa > 0)) return Bad("youngs_modulus_Pa", youngs_modulus_Pa, "must be > 0");
  if (!(poisson_ratio > -1 && poisson_ratio < 0.5))
    return Bad("poisson_ratio", poisson_ratio, "must lie in (-1, 0.5)");
  if (!(density_kg_per_m3 > 0)) return Bad("density_kg_per_m3", density_kg_per_m3, "must be > 0");
  if (!(normal_damping_ratio >= 0)) return Bad("normal_damping_ratio", normal_damping_ratio, "must be >= 0");
  if (!(friction_grain >= 0)) return Bad("friction_grain", friction_grain, "must be >= 0");
  if (!(friction_wall >= 0)) return Bad("friction_wall", friction_wall, "must be >= 0");
  if (!(drag_damping_ratio >= 0)) return Bad("drag_damping_ratio", drag_damping_ratio, "must be >= 0");
  if (!(mass_scaling >= 1)) return Bad("mass_scaling", mass_scaling, "must be >= 1");
  if (!(unloading_stiffness_ratio >= 1))
    return Bad("unloading_stiffness_ratio", unloading_stiffness_ratio, "must be >= 1");
  if (!(time_step_safety > 0 && time_step_safety <= 1))
    return Bad("time_step_safety", time_step_safety, "must lie in (0, 1]");
  if (!(eta_floor > 0)) return Bad("eta_floor", eta_floor, "must be > 0");
  if (!(skin_fraction > 0)) return Bad("skin_fraction", skin_fraction, "must be > 0");
  return std::nullopt;
}

System::System(Options options, LawSetup law, Walls walls, std::vector<double> x_m,
               std::vector<double> y_m, std::vector<double> z_m, std::vector<double> radius_m)
    : options_(options), law_(law), walls_(walls), x_(std::move(x_m)), y_(std::move(y_m)),
      z_(std::move(z_m)), radius_(std::move(radius_m)) {
  if (auto message = options_.Validate()) throw UserError("dem options: " + *message);
  const std::size_t n = x_.size();
  MPDEM_ASSERT(y_.size() == n && z_.size() == n && radius_.size() == n, "array sizes differ");
  bulk_modulus_Pa_ = options_.youngs_modulus_Pa / (3.0 * (1.0 - 2.0 * options_.poisson_ratio));
  const auto& lp = law_.parameters;
  stiffness_exponent_ = std::max(1.5, lp.p + lp.m * (lp.p + 1.0));
  for (auto* v : {&vx_, &vy_, &vz_, &wx_, &wy_, &wz_, &fx_, &fy_, &fz_, &tx_, &ty_, &tz_, &theta_,
                  &tau_, &pressure_, &sum_eta_p_, &inv_mass_, &inv_inertia_})
    v->assign(n, 0.0);
  wall_strain_max_.assign(n * kWalls, 0.0f);
  wall_spring_.assign(n * kWalls * 3, 0.0f);
  double r_min = std::numeric_limits<double>::infinity(), r_sum = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = radius_[i];
    MPDEM_ASSERT(r > 0, "grain radius must be positive");
    const double mass = options_.mass_scaling * options_.density_kg_per_m3 * 4.0 / 3.0 * kPi * r * r * r;
    inv_mass_[i] = 1.0 / mass;
    inv_inertia_[i] = 1.0 / (0.4 * mass * r * r);
    r_min = std::min(r_min, r);
    r_sum += r;
  }
  skin_m_ = n > 0 ? options_.skin_fraction * 2.0 * r_sum / static_cast<double>(n) : 0.0;
  // Largest step: a grain held by 12 Hertz contacts at strain 0.01 (nothing softer matters).
  if (n > 0) {
    const double e_star = options_.youngs_modulus_Pa / (1 - options_.poisson_ratio * options_.poisson_ratio);
    const double k_ref = 12.0 * 1.5 * (4.0 / 3.0) * e_star * r_min * std::sqrt(0.01) / 2.0;
    const double m_min = options_.mass_scaling * options_.density_kg_per_m3 * 4.0 / 3.0 * kPi *
                         r_min * r_min * r_min;
    dt_max_s_ = options_.time_step_safety * std::sqrt(m_min / k_ref);
  }
  ComputeForces(1);
}

double System::Mass(int i) const { return 1.0 / inv_mass_[i]; }

double System::EffectiveStrain(double strain, float& strain_max, bool update) const {
  if (update && strain > static_cast<double>(strain_max)) {
    // Rounded down, so that on the loading branch strain >= eps_max and the virgin law is
    // evaluated at exactly the current strain.
    float stored = static_cast<float>(strain);
    if (static_cast<double>(stored) > strain) stored = std::nextafter(stored, -1.0f);
    strain_max = stored;
  }
  const double e_max = strain_max;
  if (strain >= e_max) return strain;
  const double s = options_.unloading_stiffness_ratio;
  return std::max(e_max - s * (e_max - strain), strain - e_max * (1.0 - 1.0 / s));
}

bool System::NeedsRebuild() const {
  if (offsets_.empty()) return true;
  if (law_.parameters.beta * max_theta_ > list_reach_) return true;
  const double limit2 = 0.25 * skin_m_ * skin_m_;
  const int n = size();
  for (int i = 0; i < n; ++i) {
    const double dx = x_[i] - x0_[i], dy = y_[i] - y0_[i], dz = z_[i] - z0_[i];
    if (dx * dx + dy * dy + dz * dz > limit2) return true;
  }
  return false;
}

void System::BuildNeighbours(int threads) {
  const int n = size();
  ++rebuilds_;
  // Bulging reach: a contact exists while eps > -beta theta; keep room for theta to double.
  list_reach_ = law_.parameters.beta * std::max(2.0 * max_theta_, 1.0);
  double r_max = 0.0;
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi{-lo.x, -lo.y, -lo.z};
  for (int i = 0; i < n; ++i) {
    r_max = std::max(r_max, radius_[i]);
    lo = {std::min(lo.x, x_[i]), std::min(lo.y, y_[i]), std::min(lo.z, z_[i])};
    hi = {std::max(hi.x, x_[i]), std::max(hi.y, y_[i]), std::max(hi.z, z_[i])};
  }
  list_margin_m_ = skin_m_;
  const double cell = 2.0 * r_max * (1.0 + list_reach_) + skin_m_;
  auto cells_along = [&](double extent) {
    return std::max(1, static_cast<int>(std::min(extent / cell, 1e6)));
  };
  const int nx = n ? cells_along(hi.x - lo.x) : 1, ny = n ? cells_along(hi.y - lo.y) : 1,
            nz = n ? cells_along(hi.z - lo.z) : 1;
  const double sx = (hi.x - lo.x) / nx, sy = (hi.y - lo.y) / ny, sz = (hi.z - lo.z) / nz;
  auto cell_of = [&](double v, double l, double s, int nc) {
    if (!(s > 0)) return 0;
    return std::clamp(static_cast<int>((v - l) / s), 0, nc - 1);
  };
  const std::size_t ncell = static_cast<std::size_t>(nx) * ny * nz;
  std::vector<std::int32_t> cell_start(ncell + 1, 0), cell_grain(n);
  std::vector<std::int32_t> grain_cell(n);
  for (int i = 0; i < n; ++i) {
    const int c = (cell_of(z_[i], lo.z, sz, nz) * ny + cell_of(y_[i], lo.y, sy, ny)) * nx +
                  cell_of(x_[i], lo.x, sx, nx);
    grain_cell[i] = c;
    ++cell_start[c + 1];
  }
  for (std::size_t c = 0; c < ncell; ++c) cell_start[c + 1] += cell_start[c];
  {
    std::vector<std::int32_t> fill(cell_start.begin(), cell_start.end() - 1);
    for (int i = 0; i < n; ++i) cell_grain[fill[grain_cell[i]]++] = i;
  }
  const double reach = list_reach_, skin = skin_m_;
  // Visits every j != i within the list cutoff of i, in cell order.
  auto for_neighbours = [&](int i, auto&& visit) {
    const int c = grain_cell[i];
    const int ix = c % nx, iy = (c / nx) % ny, iz = c / (nx * ny);
    for (int kz = std::max(0, iz - 1); kz <= std::min(nz - 1, iz + 1); ++kz)
      for (int ky = std::max(0, iy - 1); ky <= std::min(ny - 1, iy + 1); ++ky)
        for (int kx = std::max(0, ix - 1); kx <= std::min(nx - 1, ix + 1); ++kx) {
          const int cc = (kz * ny + ky) * nx + kx;
          for (int q = cell_start[cc]; q < cell_start[cc + 1]; ++q) {
            const int j = cell_grain[q];
            if (j == i) continue;
            const double cut = (radius_[i] + radius_[j]) * (1.0 + reach) + skin;
            const double dx = x_[j] - x_[i], dy = y_[j] - y_[i], dz = z_[j] - z_[i];
            if (dx * dx + dy * dy + dz * dz < cut * cut) visit(j);
          }
        }
  };
  std::vector<std::int64_t> offsets(n + 1, 0);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < n; ++i) {
    std::int64_t count = 0;
    for_neighbours(i, [&](int) { ++count; });
    offsets[i + 1] = count;
  }
  for (int i = 0; i < n; ++i) offsets[i + 1] += offsets[i];
  std::vector<std::int32_t> neighbour(offsets[n]);
  std::vector<float> strain_max(offsets[n], 0.0f), spring(3 * offsets[n], 0.0f);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < n; ++i) {
    std::int64_t e = offsets[i];
    for_neighbours(i, [&](int j) { neighbour[e++] = j; });
    std::sort(neighbour.begin() + offsets[i], neighbour.begin() + offsets[i + 1]);
    // Carry the contact history over from the old list (both sorted by j).
    if (!offsets_.empty()) {
      std::int64_t o = offsets_[i];
      const std::int64_t o_end = offsets_[i + 1];
      for (std::int64_t k = offsets[i]; k < offsets[i + 1]; ++k) {
        while (o < o_end && neighbour_[o] < neighbour[k]) ++o;
        if (o < o_end && neighbour_[o] == neighbour[k]) {
          strain_max[k] = strain_max_[o];
          for (int d = 0; d < 3; ++d) spring[3 * k + d] = spring_[3 * o + d];
        }
      }
    }
  }
  // Reverse entries: the list is symmetric (same cutoff both ways), so (j, i) exists.
  std::vector<std::int32_t> reverse(offsets[n]);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < n; ++i)
    for (std::int64_t k = offsets[i]; k < offsets[i + 1]; ++k) {
      const int j = neighbour[k];
      const auto first = neighbour.begin() + offsets[j], last = neighbour.begin() + offsets[j + 1];
      const auto it = std::lower_bound(first, last, i);
      MPDEM_ASSERT(it != last && *it == i, "neighbour list is not symmetric");
      reverse[k] = static_cast<std::int32_t>(it - first);
    }
  reverse_.swap(reverse);
  own_force_N_.assign(offsets[n], 0.0);
  // Entries whose old partner dropped out of range lose their history: they are separated
  // by more than the skin, so neither force nor memory applies any more.
  offsets_.swap(offsets);
  neighbour_.swap(neighbour);
  strain_max_.swap(strain_max);
  spring_.swap(spring);
  x0_.resize(n);
  y0_.resize(n);
  z0_.resize(n);
  for (int i = 0; i < n; ++i) {
    x0_[i] = static_cast<float>(x_[i]);
    y0_[i] = static_cast<float>(y_[i]);
    z0_[i] = static_cast<float>(z_[i]);
  }
}

void System::Pass1(int threads) {
  const int n = size();
  const auto& lp = law_.parameters;
  double max_theta = 0.0, max_strain = max_contact_strain_;
#pragma omp parallel num_threads(threads) reduction(max : max_theta, max_strain)
  {
    std::vector<double> strain, eta_p;
#pragma omp for schedule(static)
    for (int i = 0; i < n; ++i) {
      const std::int64_t begin = offsets_[i], end = offsets_[i + 1];
      strain.resize(static_cast<std::size_t>(end - begin) + kWalls);
      eta_p.resize(strain.size());
      int count = 0;
      for (std::int64_t e = begin; e < end; ++e) {
        const int j = neighbour_[e];
        const double dx = x_[j] - x_[i], dy = y_[j] - y_[i], dz = z_[j] - z_[i];
        const double length = radius_[i] + radius_[j];
        const double eps = (length - std::sqrt(dx * dx + dy * dy + dz * dz)) / length;
        max_strain = std::max(max_strain, eps);
        strain[count++] = EffectiveStrain(eps, strain_max_[e], true);
      }
      const double r = radius_[i];
      auto wall = [&](int w, double distance_m) {
        const double eps = (r - distance_m) / r;
        max_strain = std::max(max_strain, eps);
        strain[count++] = EffectiveStrain(eps, wall_strain_max_[i * kWalls + w], true);
      };
      if (walls_.cylinder)
        wall(kCylinder, walls_.cylinder_radius_m - std::sqrt(x_[i] * x_[i] + y_[i] * y_[i]));
      if (walls_.bottom) wall(kBottom, z_[i] - walls_.bottom_z_m);
      if (walls_.ram) wall(kRam, walls_.ram_z_m - z_[i]);
      const law::Grain grain = law::Grain::FromElastic(r, options_.youngs_modulus_Pa, options_.poisson_ratio);
      // eta^p of each contact comes out of pass 1: one pow per contact, not two.
      const law::GrainState<double> state = law::ComputeGrainState(lp, grain, strain.data(), count, eta_p.data());
      for (std::int64_t e = begin; e < end; ++e)
        own_force_N_[e] = law::ContactForceFromEtaP(lp, law_.variant, state, strain[e - begin], eta_p[e - begin]);
      theta_[i] = state.theta;
      tau_[i] = state.tau;
      pressure_[i] = state.pressure;
      sum_eta_p_[i] = state.sum_eta_p;
      max_theta = std::max(max_theta, state.theta);
    }
  }
  max_theta_ = max_theta;
  max_contact_strain_ = max_strain;
}

void System::Pass2(int threads, double dt_s) {
  const int n = size();
  const auto& lp = law_.parameters;
  const law::Variant variant = law_.variant;
  const double e_modulus = options_.youngs_modulus_Pa, nu = options_.poisson_ratio;
  const double s_unload = options_.unloading_stiffness_ratio;
  const double tangential_ratio = 2.0 * (1.0 - nu) / (2.0 - nu);  // Mindlin k_t / k_n
  const bool coulomb = options_.friction == Friction::kCoulomb;
  const double zeta_n = options_.normal_damping_ratio, zeta_t = options_.drag_damping_ratio;
  const double floor = options_.eta_floor, n_exp = stiffness_exponent_;
  const double gravity = options_.gravity_m_per_s2, mass_scaling = options_.mass_scaling;
  const int blocks = (n + kBlock - 1) / kBlock;
  std::vector<std::array<double, 3>> block_loads(blocks, {0.0, 0.0, 0.0});
  auto state_of = [&](int i) {
    return law::GrainState<double>{theta_[i], tau_[i], sum_eta_p_[i], pressure_[i]};
  };
  // Normal stiffness estimate (N/m) of a contact: n F/(L eta) for the multipoint part, 3/2
  // F_H/(L eps) for Hertz, eta floored; S times stiffer on the unloading branch.
  auto stiffness = [&](double f_multi, double eta, double f_hertz, double eps_eff, double length,
                       bool unloading) {
    double k = n_exp * f_multi / (length * std::max(eta, floor)) +
               1.5 * f_hertz / (length * std::max(eps_eff, floor));
    return unloading ? s_unload * k : k;
  };
  double max_k_over_m = 0.0;
#pragma omp parallel for schedule(static) num_threads(threads) reduction(max : max_k_over_m)
  for (int b = 0; b < blocks; ++b) {
    std::array<double, 3> loads{0.0, 0.0, 0.0};
    const int i_end = std::min(n, (b + 1) * kBlock);
    for (int i = b * kBlock; i < i_end; ++i) {
      Vec3 force{0.0, 0.0, -gravity / (inv_mass_[i] * mass_scaling)};
      Vec3 torque{0.0, 0.0, 0.0};
      double k_sum = 0.0;
      const Vec3 xi{x_[i], y_[i], z_[i]}, vi{vx_[i], vy_[i], vz_[i]}, wi{wx_[i], wy_[i], wz_[i]};
      const double ri = radius_[i];
      const law::Grain grain_i = law::Grain::FromElastic(ri, e_modulus, nu);
      const law::GrainState<double> state_i = state_of(i);
      for (std::int64_t e = offsets_[i]; e < offsets_[i + 1]; ++e) {
        const int j = neighbour_[e];
        const bool i_first = i < j;
        const int a = i_first ? i : j, c = i_first ? j : i;  // canonical pair (a < c)
        const Vec3 xa{x_[a], y_[a], z_[a]}, xc{x_[c], y_[c], z_[c]};
        const Vec3 d = xc - xa;
        const double dist = std::sqrt(Dot(d, d));
        const double ra = radius_[a], rc = radius_[c], length = ra + rc;
        const double eps = (length - dist) / length;
        const double eps_eff = EffectiveStrain(eps, strain_max_[e], false);
        const law::GrainState<double> sa = i_first ? state_i : state_of(a);
        const law::GrainState<double> sc = i_first ? state_of(c) : state_i;
        float* spring = &spring_[3 * e];
        // Neither grain sees this contact (eta <= 0 on both sides, no overlap): no force.
        if (eps_eff <= 0.0 && eps_eff + lp.beta * std::max(sa.theta, sc.theta) <= 0.0) {
          spring[0] = spring[1] = spring[2] = 0.0f;
          continue;
        }
        // F_ji of pass 1 from both sides (the same eps_eff: strain and memory are symmetric).
        const double f_mine = own_force_N_[e], f_theirs = own_force_N_[offsets_[j] + reverse_[e]];
        const double f_ac = i_first ? f_mine : f_theirs, f_ca = i_first ? f_theirs : f_mine;
        const double f_multi = 0.5 * (f_ac + f_ca);
        double f_hertz = law::HertzForce(lp.hertz_scale, grain_i, eps_eff);
        if (radius_[j] != ri) {
          const double f_hertz_j = law::HertzForce(lp.hertz_scale, law::Grain::FromElastic(radius_[j], e_modulus, nu), eps_eff);
          f_hertz = i_first ? 0.5 * (f_hertz + f_hertz_j) : 0.5 * (f_hertz_j + f_hertz);
        }
        const double f_elastic = f_multi + f_hertz;
        if (!(f_elastic > 0.0) || !(dist > 0.0)) {
          spring[0] = spring[1] = spring[2] = 0.0f;
          continue;
        }
        const Vec3 nrm = (1.0 / dist) * d;  // from a to c
        const double eta = 0.5 * (law::Eta(eps_eff, lp.beta, sa.theta) + law::Eta(eps_eff, lp.beta, sc.theta));
        const double k_n = stiffness(f_multi, eta, f_hertz, eps_eff, length, eps_eff < eps);
        const double m_eff = 1.0 / (inv_mass_[a] + inv_mass_[c]);
        // Velocity of c relative to a at the contact point.
        const Vec3 va{vx_[a], vy_[a], vz_[a]}, vc{vx_[c], vy_[c], vz_[c]};
        const Vec3 wa{wx_[a], wy_[a], wz_[a]}, wc{wx_[c], wy_[c], wz_[c]};
        const Vec3 v_rel = (vc - Cross(wc, rc * nrm)) - (va + Cross(wa, ra * nrm));
        const double v_n = Dot(v_rel, nrm);
        const double f_normal = std::max(0.0, f_elastic - 2.0 * zeta_n * std::sqrt(m_eff * k_n) * v_n);
        const Vec3 v_t = v_rel - v_n * nrm;
        Vec3 f_t{0.0, 0.0, 0.0};
        double k_t = 0.0;
        if (coulomb) {
          k_t = tangential_ratio * k_n;
          f_t = CoulombSpring(spring, nrm, v_t, dt_s, k_t, options_.friction_grain, f_elastic);
        } else {
          f_t = (2.0 * zeta_t * std::sqrt(m_eff * k_n)) * v_t;
        }
        const Vec3 f_a = f_t - f_normal * nrm;  // force on a
        if (i_first) {
          force = force + f_a;
          torque = torque + Cross(ra * nrm, f_t);
        } else {
          force = force - f_a;
          torque = torque + Cross(rc * nrm, f_t);
        }
        k_sum += k_n + k_t;
      }
      // Walls: a mirror grain pushing with F_ai + Hertz (DESIGN section 4).
      auto wall = [&](int w, double distance_m, Vec3 nrm, Vec3 v_wall) {
        const double eps = (ri - distance_m) / ri;
        const double eps_eff = EffectiveStrain(eps, wall_strain_max_[i * kWalls + w], false);
        const double f_multi = law::ContactForce(lp, variant, state_i, eps_eff);
        const double f_hertz = law::HertzForce(lp.hertz_scale, grain_i, eps_eff);
        const double f_elastic = f_multi + f_hertz;
        float* spring = &wall_spring_[3 * (i * kWalls + w)];
        if (!(f_elastic > 0.0)) {
          spring[0] = spring[1] = spring[2] = 0.0f;
          return;
        }
        const double eta = law::Eta(eps_eff, lp.beta, state_i.theta);
        const double k_n = stiffness(f_multi, eta, f_hertz, eps_eff, ri, eps_eff < eps);
        const double m_i = 1.0 / inv_mass_[i];
        const Vec3 v_rel = v_wall - (vi + Cross(wi, ri * nrm));
        const double v_n = Dot(v_rel, nrm);
        const double f_normal = std::max(0.0, f_elastic - 2.0 * zeta_n * std::sqrt(m_i * k_n) * v_n);
        const Vec3 v_t = v_rel - v_n * nrm;
        Vec3 f_t{0.0, 0.0, 0.0};
        double k_t = 0.0;
        if (coulomb) {
          k_t = tangential_ratio * k_n;
          f_t = CoulombSpring(spring, nrm, v_t, dt_s, k_t, options_.friction_wall, f_elastic);
        } else {
          f_t = (2.0 * zeta_t * std::sqrt(m_i * k_n)) * v_t;
        }
        force = force + (f_t - f_normal * nrm);
        torque = torque + Cross(ri * nrm, f_t);
        k_sum += k_n + k_t;
        loads[w] += f_normal;
      };
      if (walls_.cylinder) {
        const double rho = std::sqrt(xi.x * xi.x + xi.y * xi.y);
        if (rho > 0.0)
          wall(kCylinder, walls_.cylinder_radius_m - rho, Vec3{xi.x / rho, xi.y / rho, 0.0},
               Vec3{0.0, 0.0, 0.0});
      }
      if (walls_.bottom)
        wall(kBottom, xi.z - walls_.bottom_z_m, Vec3{0.0, 0.0, -1.0}, Vec3{0.0, 0.0, 0.0});
      if (walls_.ram)
        wall(kRam, walls_.ram_z_m - xi.z, Vec3{0.0, 0.0, 1.0},
             Vec3{0.0, 0.0, walls_.ram_velocity_m_per_s});
      fx_[i] = force.x;
      fy_[i] = force.y;
      fz_[i] = force.z;
      tx_[i] = torque.x;
      ty_[i] = torque.y;
      tz_[i] = torque.z;
      max_k_over_m = std::max(max_k_over_m, k_sum * inv_mass_[i]);
    }
    block_loads[b] = loads;
  }
  WallLoads totals;
  for (const auto& l : block_loads) {
    totals.cylinder_radial_force_N += l[kCylinder];
    totals.bottom_force_N += l[kBottom];
    totals.ram_force_N += l[kRam];
  }
  loads_ = totals;
  max_stiffness_ratio_ = max_k_over_m;
}

void System::ComputeForces(int threads) {
  if (NeedsRebuild()) BuildNeighbours(threads);
  Pass1(threads);
  Pass2(threads, 0.0);
  const double dt = max_stiffness_ratio_ > 0
                        ? options_.time_step_safety / std::sqrt(max_stiffness_ratio_)
                        : dt_max_s_;
  dt_s_ = std::min(dt, dt_max_s_);
}

void System::Step(int threads) {
  if (NeedsRebuild()) BuildNeighbours(threads);
  const double dt = dt_s_;
  Pass1(threads);
  Pass2(threads, dt);
  const int n = size();
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < n; ++i) {
    vx_[i] += dt * inv_mass_[i] * fx_[i];
    vy_[i] += dt * inv_mass_[i] * fy_[i];
    vz_[i] += dt * inv_mass_[i] * fz_[i];
    wx_[i] += dt * inv_inertia_[i] * tx_[i];
    wy_[i] += dt * inv_inertia_[i] * ty_[i];
    wz_[i] += dt * inv_inertia_[i] * tz_[i];
    x_[i] += dt * vx_[i];
    y_[i] += dt * vy_[i];
    z_[i] += dt * vz_[i];
  }
  walls_.ram_z_m += dt * walls_.ram_velocity_m_per_s;
  time_s_ += dt;
  ++steps_;
  // Next step from the stiffness just seen: dt = C / sqrt(max K/m), growing by <= 5%.
  double next = max_stiffness_ratio_ > 0 ? options_.time_step_safety / std::sqrt(max_stiffness_ratio_)
                                         : dt_max_s_;
  next = std::min({next, 1.05 * dt, dt_max_s_});
  dt_s_ = next;
}

Measures System::Measure() const {
  Measures m;
  const int n = size();
  std::int64_t contact_ends = 0;
  double overlap_sum = 0.0;
  for (int i = 0; i < n; ++i) {
    m.kinetic_energy_J += 0.5 / inv_mass_[i] * (vx_[i] * vx_[i] + vy_[i] * vy_[i] + vz_[i] * vz_[i]) +
                          0.5 / inv_inertia_[i] * (wx_[i] * wx_[i] + wy_[i] * wy_[i] + wz_[i] * wz_[i]);
    m.max_speed_m_per_s =
        std::max(m.max_speed_m_per_s, std::sqrt(vx_[i] * vx_[i] + vy_[i] * vy_[i] + vz_[i] * vz_[i]));
    for (std::int64_t e = offsets_[i]; e < offsets_[i + 1]; ++e) {
      const int j = neighbour_[e];
      const double dx = x_[j] - x_[i], dy = y_[j] - y_[i], dz = z_[j] - z_[i];
      const double length = radius_[i] + radius_[j];
      const double eps = (length - std::sqrt(dx * dx + dy * dy + dz * dz)) / length;
      if (eps > 0.0) {
        ++contact_ends;
        overlap_sum += eps;
        m.max_overlap = std::max(m.max_overlap, eps);
      }
    }
    const double r = radius_[i];
    if (walls_.cylinder)
      m.max_overlap = std::max(m.max_overlap,
                               (r - (walls_.cylinder_radius_m - std::sqrt(x_[i] * x_[i] + y_[i] * y_[i]))) / r);
    if (walls_.bottom) m.max_overlap = std::max(m.max_overlap, (r - (z_[i] - walls_.bottom_z_m)) / r);
    if (walls_.ram) m.max_overlap = std::max(m.max_overlap, (r - (walls_.ram_z_m - z_[i])) / r);
  }
  m.contacts = contact_ends / 2;
  m.coordination = n > 0 ? static_cast<double>(contact_ends) / n : 0.0;
  m.mean_overlap = contact_ends > 0 ? overlap_sum / static_cast<double>(contact_ends) : 0.0;
  return m;
}

std::vector<std::pair<int, int>> System::BruteForcePairs(double cutoff_margin_m) const {
  std::vector<std::pair<int, int>> pairs;
  const int n = size();
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double cut = (radius_[i] + radius_[j]) * (1.0 + list_reach_) + cutoff_margin_m;
      const double dx = x_[j] - x_[i], dy = y_[j] - y_[i], dz = z_[j] - z_[i];
      if (dx * dx + dy * dy + dz * dz < cut * cut) pairs.emplace_back(i, j);
    }
  return pairs;
}

std::vector<std::pair<int, int>> System::ListedPairs() const {
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < size(); ++i)
    for (std::int64_t e = offsets_[i]; e < offsets_[i + 1]; ++e)
      if (neighbour_[e] > i) pairs.emplace_back(i, neighbour_[e]);
  return pairs;
}

std::size_t System::MemoryBytes() const {
  std::size_t bytes = 0;
  for (const auto* v : {&x_, &y_, &z_, &vx_, &vy_, &vz_, &wx_, &wy_, &wz_, &fx_, &fy_, &fz_, &tx_,
                        &ty_, &tz_, &radius_, &inv_mass_, &inv_inertia_, &theta_, &tau_, &pressure_,
                        &sum_eta_p_})
    bytes += v->capacity() * sizeof(double);
  for (const auto* v : {&x0_, &y0_, &z0_, &wall_strain_max_, &wall_spring_, &strain_max_, &spring_})
    bytes += v->capacity() * sizeof(float);
  bytes += offsets_.capacity() * sizeof(std::int64_t) + neighbour_.capacity() * sizeof(std::int32_t) +
           reverse_.capacity() * sizeof(std::int32_t) + own_force_N_.capacity() * sizeof(double);
  return bytes;
}

}  // namespace mpdem::validate::dem
