// The PD grain's parameter rows, shared by the stages that build PD grains.
#include "mpdem/calibrate/pd/grain_params.h"

namespace mpdem::calibrate::pd {

using engine::ParamType;

LpsMaterial GrainMaterialOptions::Material() const {
  LpsMaterial m;
  m.bulk_modulus_Pa = youngs_modulus_Pa / (3.0 * (1.0 - 2.0 * poisson_ratio));
  m.shear_modulus_Pa = youngs_modulus_Pa / (2.0 * (1.0 + poisson_ratio));
  m.yield_stress_Pa = yield_stress_Pa;
  m.critical_stretch = critical_stretch.value_or(0.0);
  m.dilatation = dilatation;
  m.stabilization = stabilization;
  m.bonded_repulsion_ratio = bonded_repulsion_ratio;
  if (crush_pressure_Pa) {
    m.crush_pressure_Pa = *crush_pressure_Pa;
    m.crush_hardening_Pa = crush_hardening_Pa;
    m.porosity = porosity;
  }
  return m;
}

std::optional<std::string> GrainMaterialOptions::Validate() const { return grain.Validate(); }

const engine::ParamTable<GrainMaterialOptions>& GrainMaterialTable() {
  using O = GrainMaterialOptions;
  using G = GrainOptions;
  static const auto* table = &(*new engine::ParamTable<O>)
      .Add("radius_m", &O::grain, &G::radius_m,
           {.unit = "m", .minimum = 0.0, .exclusive_minimum = true, .doc = "grain radius R"})
      .AddEnum("node_set", &O::grain, &G::node_set, {NodeSet::kShells, NodeSet::kCubic}, &ToString,
               {.doc = "shells: concentric shells, surface at R - h/2 everywhere; cubic: simple cubic lattice"})
      .Add("nodes_across", &O::grain, &G::nodes_across,
           {.unit = "1", .minimum = 4, .maximum = 200,
            .doc = "nodes across a grain diameter, h = 2R/n (even for shells); for one grain under plates, 24 "
                   "is where the plate force at strain 0.1 and 0.2 changes by < 5% in every default case "
                   "from 24 to 28, not from 20 to 24 (data/pd/convergence.md)"})
      .Add("horizon_factor", &O::grain, &G::horizon_factor,
           {.unit = "1", .minimum = 1.0, .maximum = 6.0, .doc = "horizon delta = factor * h"})
      .AddEnum("influence", &O::grain, &G::influence, {Influence::kOne, Influence::kInverseLength},
               &ToString, {.doc = "influence function omega(|xi|): 1 or 1/|xi| (LAMMPS)"})
      .Add("partial_volume", &O::grain, &G::partial_volume,
           {.doc = "taper V_j by (delta + h/2 - |xi|)/h for bonds near the horizon"})
      .Add("lattice_perturbation", &O::grain, &G::lattice_perturbation,
           {.unit = "1", .minimum = 0.0, .maximum = 0.5, .exclusive_maximum = true,
            .doc = "random move of each node coordinate, U(-p, p) * h (seeded)"})
      .Add("random_rotation", &O::grain, &G::random_rotation, {.doc = "rotate the node set by a seeded random rotation"})
      .Add("seed", &O::grain, &G::seed, {.minimum = 0, .doc = "seed of the perturbation and rotation"})
      .Add("youngs_modulus_Pa", &O::youngs_modulus_Pa,
           {.unit = "Pa", .minimum = 0.0, .exclusive_minimum = true, .doc = "Young's modulus E"})
      .Add("poisson_ratio", &O::poisson_ratio,
           {.unit = "1", .minimum = -1.0, .maximum = 0.5, .exclusive_minimum = true, .exclusive_maximum = true,
            .doc = "Poisson ratio, in (-1, 0.5)"})
      .Add("density_kg_per_m3", &O::density_kg_per_m3,
           {.unit = "kg/m^3", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "grain density (metadata for the DEM; quasi-static solve)"})
      .Add("yield_stress_Pa", &O::yield_stress_Pa,
           {.unit = "Pa", .minimum = 0.0, .doc = "von Mises yield stress; 0 = elastic"})
      .Add("critical_stretch", &O::critical_stretch,
           {.unit = "1", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "bond breaks beyond this stretch; null = no fracture"})
      .AddEnum("dilatation", &O::dilatation, {Dilatation::kFinite, Dilatation::kLinear}, &ToString,
               {.doc = "finite: dilatation exact for finite uniform strain and blind to simple shear (stable "
                       "when confined); linear: Silling's LPS dilatation (LAMMPS peri/lps)"})
      .Add("stabilization", &O::stabilization,
           {.unit = "1", .minimum = 0.0, .maximum = 10.0,
            .doc = "gamma of the non-affine stabilisation, G = gamma alpha (p/mu)^2; 0 = off (the lattice "
                   "of a confined grain then fails beyond a few GPa)"})
      .Add("bonded_repulsion_ratio", &O::bonded_repulsion_ratio,
           {.unit = "1", .minimum = 0.1, .maximum = 1.0,
            .doc = "a bond compressed below this fraction of its length also engages the node-node repulsion "
                   "(EMU and LAMMPS peri use 0.9, which stiffens a confined grain by 8%)"})
      .Add("crush_pressure_Pa", &O::crush_pressure_Pa,
           {.unit = "Pa", .minimum = 0.0, .exclusive_minimum = true,
            .doc = "porous grain: pressure at which pores start to close; null = solid grain"})
      .Add("crush_hardening_Pa", &O::crush_hardening_Pa,
           {.unit = "Pa", .minimum = 0.0,
            .doc = "porous grain: rise of the crush pressure per unit plastic volume strain"})
      .Add("porosity", &O::porosity,
           {.unit = "1", .minimum = 0.0, .maximum = 0.9, .exclusive_minimum = true,
            .doc = "porous grain: pore volume fraction, the most the crush can compact"});
  return *table;
}

}  // namespace mpdem::calibrate::pd
