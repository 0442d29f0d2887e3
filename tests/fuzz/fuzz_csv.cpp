// libFuzzer harness for the plate-curve CSV import (import.plate_curves): the input is the
// file's content. Every rejection must be a UserError whose message is one line of at most
// 700 bytes; an accepted file must give curves a fit can use (finite, non-negative forces,
// distances in (0, 2R], at least one force > 0). Anything else is a finding.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

#include "mpdem/calibrate/fit/csv_import.h"
#include "mpdem/engine/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  // The first byte chooses whether a case is named (the rest of the first line), as the
  // `case` parameter would.
  std::optional<std::string> which;
  std::string body = text;
  if (!text.empty() && text[0] == '@') {
    const auto eol = text.find('\n');
    which = text.substr(1, eol == std::string::npos ? std::string::npos : eol - 1);
    body = eol == std::string::npos ? "" : text.substr(eol + 1);
  }
  std::istringstream in(body);
  const double radius = 5e-4;
  try {
    const auto r = mpdem::calibrate::fit::ParsePlateCurvesCsv(in, "fuzz.csv", which, radius, 5e9, 0.4);
    bool any = false;
    for (int s = 0; s < r.curves.steps(); ++s)
      for (int a = 0; a < mpdem::calibrate::kPlates; ++a) {
        if (!r.curves.present[a]) continue;
        const double f = r.curves.force_N[s * mpdem::calibrate::kPlates + a];
        const double d = r.curves.distance_m[s * mpdem::calibrate::kPlates + a];
        if (!std::isfinite(f) || f < 0 || !(d > 0) || d > 2 * radius) std::abort();
        any |= f > 0;
      }
    if (!any) std::abort();
  } catch (const mpdem::UserError& e) {
    const std::string m = e.what();
    if (m.find('\n') != std::string::npos || m.size() > 700) {
      std::fprintf(stderr, "bad message (%zu bytes): %.300s\n", m.size(), m.c_str());
      std::abort();
    }
  }
  return 0;
}
