#include "mpdem/validate/register.h"

#include "stages.h"

namespace mpdem::validate {

void RegisterValidateStages(engine::Registry& registry, engine::BenchRegistry& benches) {
  RegisterDemStages(registry, benches);
  RegisterReportStages(registry, benches);
}

}  // namespace mpdem::validate
