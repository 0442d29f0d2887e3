// The PD grain as a user declares it: node set, material, plasticity, porous crush and fracture.
// One table of these parameters, included by every stage that builds PD grains
// (pd.plate_confinement, pd.die_compaction), so each is declared once.
#pragma once

#include <optional>

#include "mpdem/calibrate/pd/grain.h"
#include "mpdem/calibrate/pd/lps.h"
#include "mpdem/engine/param_table.h"

namespace mpdem::calibrate::pd {

// Member initialisers are the defaults of pd.plate_confinement.
struct GrainMaterialOptions {
  GrainOptions grain;
  double youngs_modulus_Pa = 5e9;     // Avicel PH-102 grain
  double poisson_ratio = 0.4;
  double density_kg_per_m3 = 1560.0;  // metadata for the DEM (the solves are quasi-static)
  double yield_stress_Pa = 190e6;     // von Mises; 0: elastic
  std::optional<double> critical_stretch;  // nullopt: no fracture
  Dilatation dilatation = LpsMaterial{}.dilatation;
  double stabilization = LpsMaterial{}.stabilization;  // gamma of the non-affine stabilisation
  double bonded_repulsion_ratio = LpsMaterial{}.bonded_repulsion_ratio;
  std::optional<double> crush_pressure_Pa;  // nullopt: solid grain (no porous crush)
  double crush_hardening_Pa = 1e9;
  double porosity = 0.2;

  // The kernel's material (moduli from E and nu). Validate() first.
  LpsMaterial Material() const;
  // grain.Validate(); empty when valid, else "field: value ... why".
  std::optional<std::string> Validate() const;
};

// The rows (radius_m, node_set, nodes_across, ..., porosity). A stage whose grains take their
// radii elsewhere includes it without "radius_m".
const engine::ParamTable<GrainMaterialOptions>& GrainMaterialTable();

}  // namespace mpdem::calibrate::pd
