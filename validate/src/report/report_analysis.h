// Small analyses the report draws and states, on top of validate.compare's own tools
// (mpdem/validate/compare.h: reference CSV, first-crossing interpolation, Heckel fit), so the
// report's lines and numbers are the ones the comparison computes. The report also states
// how close a run comes to the reference when no comparison was given.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mpdem/validate/compare.h"
#include "report_inputs.h"

namespace mpdem::validate::report {

// The loading branch (phase 0) of a compaction, as validate.compare uses it.
struct Branch {
  std::vector<double> stress_Pa, density,
      ratio;  // ratio = sigma_l / sigma_a (0 where sigma_a <= 0)
};
Branch LoadingBranch(const CompactionInput& c);

// Simulation vs reference at the reference stresses the loading branch reaches.
struct Closeness {
  int points = 0;                   // reference points compared
  int points_outside = 0;           // reference points beyond the simulated stress range
  double density_mean_error = 0.0;  // sim - ref (bias)
  double density_rms_error = 0.0;
  double density_max_abs_error = 0.0;
  double density_max_error_at_Pa = 0.0;
  int ratio_points = 0;
  double ratio_rms_error = 0.0;
  double ratio_mean_error = 0.0;
};
Closeness Compare(const CompactionInput& c, const ReferenceCurve& ref);

// Heckel line of the loading branch / of the reference over [lo, hi].
std::optional<HeckelFit> HeckelOf(const CompactionInput& c, double lo_Pa, double hi_Pa);
std::optional<HeckelFit> HeckelOf(const ReferenceCurve& ref, double lo_Pa, double hi_Pa);

// "%.{digits}g" in the C locale.
std::string Fmt(double v, int digits = 4);

}  // namespace mpdem::validate::report
