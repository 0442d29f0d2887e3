#include <gtest/gtest.h>

#include <cmath>

#include "mpdem/calibrate/plates.h"
#include "mpdem/engine/error.h"

namespace mpdem::calibrate {
namespace {

TEST(Plates, NormalsAreUnitOpposedAndDodecahedral) {
  const auto& n = PlateNormals();
  const double phi = 0.5 * (1 + std::sqrt(5.0));
  EXPECT_NEAR(n[0][1] * std::sqrt(1 + phi * phi), 1.0, 1e-15);  // n_0 = (0,1,phi)/|.|
  for (int a = 0; a < kPlates; ++a) {
    EXPECT_NEAR(n[a][0] * n[a][0] + n[a][1] * n[a][1] + n[a][2] * n[a][2], 1.0, 1e-15);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(n[OppositePlate(a)][c], -n[a][c]);
    // Every face of a dodecahedron has 5 neighbours at n.m = 1/sqrt5 and 5 at -1/sqrt5.
    int near = 0, far = 0;
    for (int b = 0; b < kPlates; ++b) {
      const double d = n[a][0] * n[b][0] + n[a][1] * n[b][1] + n[a][2] * n[b][2];
      near += std::abs(d - 1 / std::sqrt(5.0)) < 1e-12;
      far += std::abs(d + 1 / std::sqrt(5.0)) < 1e-12;
    }
    EXPECT_EQ(near, 5);
    EXPECT_EQ(far, 5);
  }
}

TEST(Plates, NamedCases) {
  const auto u = ParseLoadingCase("uniaxial");
  for (int a = 0; a < kPlates; ++a) EXPECT_EQ(u.present[a], a == 0 || a == 6);
  EXPECT_EQ(u.rate[0], 1.0);
  const auto t = ParseLoadingCase("triaxial");
  for (int a = 0; a < kPlates; ++a) EXPECT_TRUE(t.present[a] && t.rate[a] == 1.0);
  const auto r = ParseLoadingCase("ratio:0.25");
  EXPECT_EQ(r.rate[0], 1.0);
  EXPECT_EQ(r.rate[6], 1.0);
  EXPECT_EQ(r.rate[3], 0.25);
  EXPECT_TRUE(r.present[3]);
  const auto z = ParseLoadingCase("ratio:0");
  EXPECT_TRUE(z.present[5] && z.rate[5] == 0.0);
}

TEST(Plates, ExplicitRatesWithAbsentPlates) {
  engine::Json rates = engine::Json::array({1, nullptr, 0.5, nullptr, nullptr, nullptr, 1, nullptr,
                                            0.5, nullptr, nullptr, nullptr});
  const auto c = ParseLoadingCase(rates);
  EXPECT_TRUE(c.present[0] && c.present[2] && c.present[6] && c.present[8]);
  EXPECT_FALSE(c.present[1]);
  EXPECT_EQ(c.rate[2], 0.5);
  EXPECT_EQ(c.max_rate(), 1.0);
}

void ExpectError(const engine::Json& value, const std::string& fragment) {
  try {
    ParseLoadingCase(value, "case");
    FAIL() << "accepted " << value.dump();
  } catch (const UserError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("case: ", 0), 0u) << msg;
    EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  }
}

TEST(Plates, BadCasesNameTheProblem) {
  ExpectError("biaxial", "unknown loading case");
  ExpectError("ratio:", "needs a number");
  ExpectError("ratio:x", "needs a number");
  ExpectError("ratio:-1", ">= 0");
  ExpectError(engine::Json::array({1, 1}), "exactly 12");
  ExpectError(engine::Json::array({nullptr, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr,
                                   nullptr, nullptr, nullptr, nullptr, nullptr}),
              "at least one plate");
  ExpectError(engine::Json::array({1, "a", 1, 1, 1, 1, 1, 1, 1, 1, 1, 1}), "plate 1");
  ExpectError(42, "string or an array");
}

}  // namespace
}  // namespace mpdem::calibrate
