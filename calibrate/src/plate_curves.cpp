#include "mpdem/calibrate/plate_curves.h"

#include <cmath>
#include <limits>

#include "mpdem/engine/error.h"

namespace mpdem::calibrate {

void PlateCurves::SetMaterial(double radius, double youngs_modulus, double poisson) {
  radius_m = radius;
  youngs_modulus_Pa = youngs_modulus;
  poisson_ratio = poisson;
  bulk_modulus_Pa = youngs_modulus / (3.0 * (1.0 - 2.0 * poisson));
  shear_modulus_Pa = youngs_modulus / (2.0 * (1.0 + poisson));
}

void PlateCurves::Write(engine::ArtifactWriter& out) const {
  const auto n = static_cast<std::size_t>(steps());
  MPDEM_ASSERT(distance_m.size() == n * kPlates && force_N.size() == n * kPlates,
               "plate curve arrays must be steps x 12");
  out.WriteDoubles("plate_distance_m", distance_m, {n, kPlates});
  out.WriteDoubles("plate_force_N", force_N, {n, kPlates});
  std::vector<std::int64_t> present_i(kPlates), valid_i(n);
  for (int a = 0; a < kPlates; ++a) present_i[a] = present[a] ? 1 : 0;
  for (std::size_t s = 0; s < n; ++s) valid_i[s] = step_valid[s] ? 1 : 0;
  out.WriteInts("plate_present", present_i, {kPlates});
  out.WriteInts("step_valid", valid_i, {n});
  MPDEM_ASSERT(step_phase.empty() || step_phase.size() == n, "step_phase must be empty or [steps]");
  std::vector<std::int64_t> phase_i(n, 0);
  for (std::size_t s = 0; s < step_phase.size(); ++s) phase_i[s] = step_phase[s];
  out.WriteInts("step_phase", phase_i, {n});
  out.WriteDoubles("plate_rate", rate, {kPlates});
  out.SetAttribute("", "radius_m", radius_m);
  out.SetAttribute("", "youngs_modulus_Pa", youngs_modulus_Pa);
  out.SetAttribute("", "poisson_ratio", poisson_ratio);
  out.SetAttribute("", "bulk_modulus_Pa", bulk_modulus_Pa);
  out.SetAttribute("", "shear_modulus_Pa", shear_modulus_Pa);
  out.SetAttribute("", "case", case_name);
  out.SetAttribute("", "source", source);
}

PlateCurves PlateCurves::Read(const engine::ArtifactReader& in) {
  PlateCurves c;
  const std::string where = in.file().string();
  for (const char* name : {"plate_distance_m", "plate_force_N", "plate_present", "step_valid"})
    if (!in.Has(name))
      throw TaskError(where + ": not a plate-curve artifact (no dataset '" + name + "')");
  std::vector<std::size_t> dims;
  c.distance_m = in.ReadDoubles("plate_distance_m", &dims);
  if (dims.size() != 2 || dims[1] != kPlates)
    throw TaskError(where + ": plate_distance_m must be [steps x 12]");
  const std::size_t n = dims[0];
  c.force_N = in.ReadDoubles("plate_force_N", &dims);
  if (dims.size() != 2 || dims[0] != n || dims[1] != kPlates)
    throw TaskError(where + ": plate_force_N must have the shape of plate_distance_m");
  const auto present = in.ReadInts("plate_present");
  const auto valid = in.ReadInts("step_valid");
  if (present.size() != kPlates || valid.size() != n)
    throw TaskError(where + ": plate_present must be [12] and step_valid [steps]");
  for (int a = 0; a < kPlates; ++a) c.present[a] = present[a] != 0;
  c.step_valid.resize(n);
  for (std::size_t s = 0; s < n; ++s) c.step_valid[s] = valid[s] != 0;
  if (in.Has("step_phase")) {
    const auto phase = in.ReadInts("step_phase");
    if (phase.size() != n) throw TaskError(where + ": step_phase must be [steps]");
    c.step_phase.resize(n);
    for (std::size_t s = 0; s < n; ++s) {
      if (phase[s] != 0 && phase[s] != 1) throw TaskError(where + ": step_phase must be 0 (loading) or 1 (unloading)");
      c.step_phase[s] = static_cast<int>(phase[s]);
    }
  }
  c.rate.fill(std::numeric_limits<double>::quiet_NaN());
  if (in.Has("plate_rate")) {
    const auto rate = in.ReadDoubles("plate_rate");
    if (rate.size() == kPlates)
      for (int a = 0; a < kPlates; ++a) c.rate[a] = rate[a];
  }
  c.SetMaterial(in.ReadAttributeDouble("", "radius_m"), in.ReadAttributeDouble("", "youngs_modulus_Pa"),
                in.ReadAttributeDouble("", "poisson_ratio"));
  c.case_name = in.ReadAttributeString("", "case");
  c.source = in.HasAttribute("", "source") ? in.ReadAttributeString("", "source") : "";
  return c;
}

}  // namespace mpdem::calibrate
