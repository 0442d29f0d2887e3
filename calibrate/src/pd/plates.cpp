#include "mpdem/calibrate/plates.h"

#include <cmath>
#include <sstream>

#include "mpdem/engine/error.h"

namespace mpdem::calibrate {

const std::array<Vec3, kPlates>& PlateNormals() {
  static const std::array<Vec3, kPlates> normals = [] {
    const double phi = 0.5 * (1.0 + std::sqrt(5.0));
    const std::array<Vec3, 6> half = {Vec3{0, 1, phi}, Vec3{0, -1, phi}, Vec3{1, phi, 0},
                                      Vec3{-1, phi, 0}, Vec3{phi, 0, 1}, Vec3{phi, 0, -1}};
    std::array<Vec3, kPlates> n{};
    for (int a = 0; a < 6; ++a) {
      const double len = std::sqrt(half[a][0] * half[a][0] + half[a][1] * half[a][1] +
                                   half[a][2] * half[a][2]);
      for (int c = 0; c < 3; ++c) {
        n[a][c] = half[a][c] / len;
        n[a + 6][c] = -n[a][c];
      }
    }
    return n;
  }();
  return normals;
}

double LoadingCase::max_rate() const {
  double r = 0.0;
  for (int a = 0; a < kPlates; ++a)
    if (present[a] && rate[a] > r) r = rate[a];
  return r;
}

LoadingCase ParseLoadingCase(const engine::Json& value, const std::string& what) {
  LoadingCase c;
  auto fail = [&](const std::string& why) -> void {
    throw UserError(what + ": " + why + " (got " + value.dump() + ")");
  };
  if (value.is_string()) {
    const std::string s = value.get<std::string>();
    c.name = s;
    if (s == "uniaxial") {
      c.present[0] = c.present[6] = true;
      c.rate[0] = c.rate[6] = 1.0;
    } else if (s == "triaxial") {
      c.present.fill(true);
      c.rate.fill(1.0);
    } else if (s.rfind("ratio:", 0) == 0) {
      const std::string number = s.substr(6);
      std::size_t used = 0;
      double lambda = 0.0;
      try {
        lambda = std::stod(number, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (number.empty() || used != number.size() || !std::isfinite(lambda))
        fail("'ratio:L' needs a number L after the colon");
      if (lambda < 0.0) fail("the lateral rate L of 'ratio:L' must be >= 0");
      c.present.fill(true);
      c.rate.fill(lambda);
      c.rate[0] = c.rate[6] = 1.0;
    } else {
      fail("unknown loading case; expected \"uniaxial\", \"triaxial\", \"ratio:L\" or an "
           "array of 12 rates (null = plate absent)");
    }
    return c;
  }
  if (!value.is_array()) fail("must be a string or an array of 12 rates");
  if (value.size() != kPlates) fail("an explicit case needs exactly 12 rates, one per plate");
  bool any_moving = false;
  for (int a = 0; a < kPlates; ++a) {
    const auto& r = value[a];
    if (r.is_null()) continue;
    if (!r.is_number()) fail("rate of plate " + std::to_string(a) + " must be a number or null");
    const double rate = r.get<double>();
    if (!std::isfinite(rate) || rate < 0.0)
      fail("rate of plate " + std::to_string(a) + " must be finite and >= 0");
    c.present[a] = true;
    c.rate[a] = rate;
    any_moving = any_moving || rate > 0.0;
  }
  if (!any_moving) fail("at least one plate must move (rate > 0)");
  c.name = value.dump();
  return c;
}

}  // namespace mpdem::calibrate
