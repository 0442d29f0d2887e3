#include "report_analysis.h"

#include <cmath>
#include <cstdio>

namespace mpdem::validate::report {

std::string Fmt(double v, int digits) {
  if (!std::isfinite(v)) return std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

Branch LoadingBranch(const CompactionInput& c) {
  Branch b;
  for (std::size_t i = 0; i < c.axial_stress_Pa.size(); ++i) {
    if (c.unloading[i]) continue;
    const double s = c.axial_stress_Pa[i];
    b.stress_Pa.push_back(s);
    b.density.push_back(c.relative_density[i]);
    b.ratio.push_back(s > 0.0 ? c.lateral_stress_Pa[i] / s : 0.0);
  }
  return b;
}

Closeness Compare(const CompactionInput& c, const ReferenceCurve& ref) {
  const Branch b = LoadingBranch(c);
  Closeness out;
  double sum = 0, sum2 = 0, rsum = 0, rsum2 = 0;
  for (std::size_t i = 0; i < ref.axial_stress_Pa.size(); ++i) {
    const double s = ref.axial_stress_Pa[i];
    const auto rho = InterpolateFirstCrossing(b.stress_Pa, b.density, s);
    if (!rho) {
      ++out.points_outside;
      continue;
    }
    const double e = *rho - ref.relative_density[i];
    ++out.points;
    sum += e, sum2 += e * e;
    if (std::abs(e) > out.density_max_abs_error) {
      out.density_max_abs_error = std::abs(e);
      out.density_max_error_at_Pa = s;
    }
    const auto ratio = InterpolateFirstCrossing(b.stress_Pa, b.ratio, s);
    if (ratio && std::isfinite(ref.radial_to_axial_ratio[i])) {
      const double r = *ratio - ref.radial_to_axial_ratio[i];
      ++out.ratio_points;
      rsum += r, rsum2 += r * r;
    }
  }
  if (out.points > 0) {
    out.density_mean_error = sum / out.points;
    out.density_rms_error = std::sqrt(sum2 / out.points);
  }
  if (out.ratio_points > 0) {
    out.ratio_mean_error = rsum / out.ratio_points;
    out.ratio_rms_error = std::sqrt(rsum2 / out.ratio_points);
  }
  return out;
}

std::optional<HeckelFit> HeckelOf(const CompactionInput& c, double lo_Pa, double hi_Pa) {
  const Branch b = LoadingBranch(c);
  return FitHeckel(b.stress_Pa, b.density, lo_Pa, hi_Pa);
}

std::optional<HeckelFit> HeckelOf(const ReferenceCurve& ref, double lo_Pa, double hi_Pa) {
  return FitHeckel(ref.axial_stress_Pa, ref.relative_density, lo_Pa, hi_Pa);
}

}  // namespace mpdem::validate::report
