// The loose packing as an artifact of its own (stage validate.packing): the DEM die compaction
// and the PD die compaction both start from it, so both models compress identical grains.
#pragma once

#include <string>

#include "mpdem/engine/artifact.h"
#include "mpdem/engine/stage.h"
#include "mpdem/validate/dem.h"

namespace mpdem::validate {

// Arrays position_m [n x 3] and radius_m [n] (metres), attributes die_radius_m and height_m (the
// loose column: bottom at z = 0, ram at z = height_m), and the point set "grains".
void WritePacking(const dem::Packing& packing, engine::ArtifactWriter& artifact);

// The packing of input `role` of a task; TaskError naming the input when it is malformed.
dem::Packing ReadPacking(const engine::InputArtifact& input);

}  // namespace mpdem::validate
