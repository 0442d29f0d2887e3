// The plate-curve artifact schema: contact force vs plate position for one loading case of
// a grain squeezed by up to 12 rigid plates (docs/design.md §3.6). Written by
// pd.plate_confinement and import.plate_curves, read by calibrate.multipoint_fit.
//
// Datasets:  plate_distance_m [steps x 12]  distance of plate a from the grain centre,
//                                            R at first contact (u = R - d)
//            plate_force_N    [steps x 12]  force on plate a, positive in compression
//            plate_present    [12]          1 if plate a exists in this case
//            step_valid       [steps]       1 if the step may be used (converged, not collapsed)
//            step_phase       [steps]       0 loading, 1 unloading (absent: every step loading)
//            plate_rate       [12]          relative inward speed (NaN when unknown)
// Root attributes: radius_m, youngs_modulus_Pa, poisson_ratio, bulk_modulus_Pa,
//            shear_modulus_Pa, case (string), source ("pd" or "import").
#pragma once

#include <array>
#include <string>
#include <vector>

#include "mpdem/engine/artifact.h"

namespace mpdem::calibrate {

inline constexpr int kPlates = 12;

struct PlateCurves {
  std::string case_name;
  std::string source;  // "pd" or "import"
  double radius_m = 0.0;
  double youngs_modulus_Pa = 0.0;
  double poisson_ratio = 0.0;
  double bulk_modulus_Pa = 0.0;   // E / (3(1 - 2 nu))
  double shear_modulus_Pa = 0.0;  // E / (2(1 + nu))
  std::array<bool, kPlates> present{};
  std::array<double, kPlates> rate{};  // NaN when unknown
  // Row-major [steps x 12].
  std::vector<double> distance_m;
  std::vector<double> force_N;
  std::vector<bool> step_valid;
  std::vector<int> step_phase;  // 0 loading, 1 unloading; empty: every step loading

  bool loading(int step) const { return step_phase.empty() || step_phase[step] == 0; }

  int steps() const { return static_cast<int>(step_valid.size()); }
  double distance(int step, int plate) const { return distance_m[step * kPlates + plate]; }
  double force(int step, int plate) const { return force_N[step * kPlates + plate]; }
  double strain(int step, int plate) const { return (radius_m - distance(step, plate)) / radius_m; }

  // Sets the elastic constants and derives k and mu.
  void SetMaterial(double radius, double youngs_modulus, double poisson);
  void Write(engine::ArtifactWriter& out) const;
  // Throws TaskError naming the file and the missing/malformed dataset.
  static PlateCurves Read(const engine::ArtifactReader& in);
};

}  // namespace mpdem::calibrate
