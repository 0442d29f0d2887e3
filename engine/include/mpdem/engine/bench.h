// Benchmark support: the `mpdem bench NAME` commands each library registers (like stage
// kinds), the Google Benchmark driver they share, and what the core a benchmark runs on
// delivers (a figure is only comparable with the machine state it was measured in).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "mpdem/engine/artifact.h"

namespace mpdem::engine {

// `mpdem bench NAME [args...]`: each library registers its benchmarks here, like stage kinds.
// The function parses its own arguments, prints its results (JSON with --json), and returns
// the exit status (0 ok, 2 bad arguments).
struct BenchCommand {
  std::string name;  // "engine", "pd", "fit", "dem"
  std::string doc;
  std::function<int(const std::vector<std::string>& args, std::ostream& out)> run;
};

class BenchRegistry {
 public:
  void Register(BenchCommand command);
  const BenchCommand* Find(const std::string& name) const;
  std::vector<std::string> Names() const;

 private:
  std::map<std::string, BenchCommand> commands_;
};

// Google Benchmark driver shared by the bench commands: runs `body` repeatedly (at least
// min_time_s) through benchmark::RegisterBenchmark and returns the mean wall nanoseconds per
// call of `body`.
double MeasureNanosecondsPerCall(const std::string& name, const std::function<void()>& body,
                                 double min_time_s = 0.5);

// Peak resident set size of this process (bytes), from getrusage.
std::int64_t PeakRssBytes();

// The kind of CPU (engine/src/cpu_description.cpp): /proc/cpuinfo's model, family and model
// numbers and vector extensions of CPU `cpu` (-1: the first), and the cache sizes (0: unknown).
struct CpuDescription {
  std::string model_name, vendor;
  int family = -1, model = -1;
  bool avx2 = false, avx512f = false;
  std::int64_t l1d_bytes = 0, l2_bytes = 0, l3_bytes = 0;
  std::string cache_source;  // where the sizes come from ("sysfs", "cpuid ..."), empty: unknown
  Json ToJson() const;
  std::string Summary() const;  // one line: "AMD EPYC (family 26 model 2, AVX-512, L1d 48 KiB, ...)"
};
CpuDescription DescribeCpu(int cpu = -1);

// What the core a bench runs on delivers now (engine/src/core_probe.cpp says why: a shared
// VM's cores differ by the load of their hardware siblings). The bench commands report it
// beside their timings.
struct CoreProbe {
  int cpu = -1;              // the CPU the probe ended on (sched_getcpu)
  std::string allowed_cpus;  // the process's affinity, e.g. "0" when pinned, "0-1" when not
  double scalar_add_ns = 0;  // per dependent scalar addition (latency)
  double vector_fma_ns = 0;  // per 256-bit FMA, 12 independent chains (throughput); 0: no AVX2/FMA
  CpuDescription kind;       // of the CPU the probe ended on
  Json ToJson() const;       // vector_fma_ns null when not measured; the kind under "cpu_kind"
};
CoreProbe ProbeCore();

// Called first in main(): the heap grows in large steps marked for transparent huge pages
// (engine/src/huge_page_heap.cpp says why and how). MPDEM_HUGE_PAGES=0 leaves malloc as it is.
// Returns whether a region was marked; HugePageHeapInUse() reports it afterwards (the bench
// commands print it).
bool UseHugePageHeap();
bool HugePageHeapInUse();

}  // namespace mpdem::engine
