// Die compaction protocol: ram loading to a target stress, unloading to zero ram force.
#include "mpdem/validate/compaction.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "mpdem/engine/error.h"

namespace mpdem::validate::dem {
namespace {
constexpr double kPi = 3.14159265358979323846;
// The packing carries load once its mean stress exceeds this fraction of the target stress;
// below, the inertial number is undefined (reported NaN) and the speed floor may apply.
constexpr double kLoadBearingFraction = 1e-3;

Snapshot TakeSnapshot(const System& system, const std::string& label, double axial_stress_Pa) {
  Snapshot s;
  const int n = system.size();
  s.time_s = system.time_s();
  s.axial_stress_Pa = axial_stress_Pa;
  s.label = label;
  s.position_m.resize(3 * n);
  s.force_N.resize(3 * n);
  const std::vector<double> x = system.x(), y = system.y(), z = system.z();
  for (int i = 0; i < n; ++i) {
    s.position_m[3 * i] = x[i];
    s.position_m[3 * i + 1] = y[i];
    s.position_m[3 * i + 2] = z[i];
    s.force_N[3 * i] = system.fx()[i];
    s.force_N[3 * i + 1] = system.fy()[i];
    s.force_N[3 * i + 2] = system.fz()[i];
  }
  s.radius_m = system.radius();
  s.theta = system.theta();
  s.tau = system.tau();
  return s;
}
}  // namespace

double RelativeDensity(const System& system, double solid_fraction) {
  double volume = 0.0;
  for (double r : system.radius()) volume += 4.0 / 3.0 * kPi * r * r * r;
  const auto& w = system.walls();
  const double height = w.ram_z_m - w.bottom_z_m;
  return volume * solid_fraction / (kPi * w.cylinder_radius_m * w.cylinder_radius_m * height);
}

CompactionSeries RunCompaction(System& system, const CompactionOptions& options, int threads,
                               const std::function<void(const CompactionSeries&)>& progress) {
  CompactionSeries out;
  Walls& walls = system.walls();
  const double area = kPi * walls.cylinder_radius_m * walls.cylinder_radius_m;
  double mean_diameter = 0.0;
  for (double r : system.radius()) mean_diameter += 2.0 * r;
  mean_diameter /= std::max(1, system.size());
  const double density = system.options().density_kg_per_m3 * system.options().mass_scaling;
  const int extra_snapshots = std::max(0, options.snapshots - 3);
  int next_extra = 1;
  int phase = 0;  // 0 loading, 1 unloading
  walls.ram_velocity_m_per_s = -options.ram_speed_m_per_s;
  out.fill_relative_density = RelativeDensity(system, options.solid_fraction);
  if (options.snapshots >= 2) out.snapshots.push_back(TakeSnapshot(system, "start", 0.0));

  auto record = [&]() {
    const WallLoads& loads = system.loads();
    const Measures m = system.Measure();
    const double height = walls.ram_z_m - walls.bottom_z_m;
    const double axial = loads.ram_force_N / area;
    const double lateral = loads.cylinder_radial_force_N / (2.0 * kPi * walls.cylinder_radius_m * height);
    out.time_s.push_back(system.time_s());
    out.ram_position_m.push_back(walls.ram_z_m);
    out.axial_stress_Pa.push_back(axial);
    out.bottom_stress_Pa.push_back(loads.bottom_force_N / area);
    out.lateral_stress_Pa.push_back(lateral);
    out.relative_density.push_back(RelativeDensity(system, options.solid_fraction));
    out.coordination.push_back(m.coordination);
    out.mean_overlap.push_back(m.mean_overlap);
    out.max_overlap.push_back(m.max_overlap);
    out.kinetic_energy_J.push_back(m.kinetic_energy_J);
    out.time_step_s.push_back(system.dt_s());
    out.phase.push_back(phase);
    // Inertial number I = gamma_dot d sqrt(rho_s / P) (GDR MiDi, Eur. Phys. J. E 14:341, 2004),
    // gamma_dot = ram speed / height, P = mean stress (sigma_a + 2 sigma_l)/3 with the scaled
    // density; undefined (NaN) while the packing carries less than 1e-3 of the target stress.
    const double pressure = (axial + 2.0 * lateral) / 3.0;
    double inertial = std::numeric_limits<double>::quiet_NaN();
    if (pressure > kLoadBearingFraction * options.max_axial_stress_Pa) {
      inertial = std::abs(walls.ram_velocity_m_per_s) / height * mean_diameter * std::sqrt(density / pressure);
      out.max_inertial_number = std::max(out.max_inertial_number, inertial);
    }
    out.inertial_number.push_back(inertial);
    out.max_relative_density = std::max(out.max_relative_density, out.relative_density.back());
    out.max_axial_stress_Pa = std::max(out.max_axial_stress_Pa, axial);
    if (progress) progress(out);
  };

  record();
  while (true) {
    if (system.steps() >= options.max_steps) {
      std::ostringstream s;
      s << "die compaction did not " << (phase == 0 ? "reach max_axial_stress_Pa" : "finish unloading")
        << " within " << options.max_steps << " steps (axial stress "
        << system.loads().ram_force_N / area << " Pa); raise ram_speed_m_per_s or check the input";
      throw TaskError(s.str());
    }
    if (options.inertial_number_target > 0.0) {
      const WallLoads& l = system.loads();
      const double height = walls.ram_z_m - walls.bottom_z_m;
      const double pressure = (l.ram_force_N / area +
                               2.0 * l.cylinder_radial_force_N / (2.0 * kPi * walls.cylinder_radius_m * height)) / 3.0;
      const double v_max = options.ram_speed_m_per_s;
      auto target_speed = [&](double p) {
        return options.inertial_number_target * height * std::sqrt(std::max(p, 0.0) / density) / mean_diameter;
      };
      // The floor never exceeds the target speed at the load-bearing threshold, so wherever I
      // is defined (P above it) the ram keeps I <= target, also in the unloading tail.
      const double floor = std::min(options.min_speed_fraction * v_max,
                                    target_speed(kLoadBearingFraction * options.max_axial_stress_Pa));
      const double v = std::clamp(target_speed(pressure), std::min(floor, v_max), v_max);
      walls.ram_velocity_m_per_s = phase == 0 ? -v : v;
    }
    system.Step(threads);
    const double axial = system.loads().ram_force_N / area;
    const bool output_now = system.steps() % options.output_every == 0;
    if (phase == 0) {
      if (next_extra <= extra_snapshots &&
          axial >= options.max_axial_stress_Pa * next_extra / (extra_snapshots + 1)) {
        out.snapshots.push_back(TakeSnapshot(system, "loading_" + std::to_string(next_extra), axial));
        ++next_extra;
      }
      if (axial >= options.max_axial_stress_Pa) {
        record();
        out.reached_target = true;
        if (options.snapshots >= 1) out.snapshots.push_back(TakeSnapshot(system, "peak", axial));
        if (!options.unload) break;
        phase = 1;
        walls.ram_velocity_m_per_s = options.ram_speed_m_per_s;
        continue;
      }
    } else if (!(system.loads().ram_force_N > 0.0)) {
      record();
      out.unloaded = true;
      break;
    }
    if (output_now) record();
  }
  out.final_relative_density = out.relative_density.back();
  if (options.snapshots >= 3) out.snapshots.push_back(TakeSnapshot(system, "end", out.axial_stress_Pa.back()));
  out.max_contact_strain = system.max_contact_strain();
  out.steps = system.steps();
  out.rebuilds = system.rebuilds();
  return out;
}

}  // namespace mpdem::validate::dem
