#include "mpdem/calibrate/register.h"

#include "stages.h"

namespace mpdem::calibrate {

void RegisterCalibrateStages(engine::Registry& registry, engine::BenchRegistry& benches) {
  RegisterPdStages(registry, benches);
  RegisterFitStages(registry, benches);
}

}  // namespace mpdem::calibrate
