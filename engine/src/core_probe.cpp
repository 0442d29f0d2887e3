// ProbeCore (stage.h): what the core a bench runs on delivers at this moment.
//
// Why: on a shared VM the virtual CPUs sit on host cores whose hardware siblings carry other
// guests' load. Measured on the 2-core development VM (2026-12-14, by a separate
// microbenchmark): with the scalar latency equal on both vCPUs, one delivered an AVX-512 FMA
// every 0.55 ns and the other every 0.82-0.86 ns, and `mpdem bench dem` took 122-131 ns per
// particle-step on the first against 161-166 on the second. Throughput-bound (vectorised) code
// feels a busy sibling more than latency-bound code, so a kernel and its peer must be compared
// on the same core, and the figures say which core and what it delivered.
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <sstream>

#include "mpdem/engine/bench.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace mpdem::engine {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Dependent scalar additions: one in flight, so the time is the adder's latency.
double ScalarAddNs() {
  constexpr long kAdds = 4'000'000;
  double x = 0.0, y = 1e-9;
  asm volatile("" : "+x"(y));  // y opaque: no folding of the chain
  const auto start = Clock::now();
  for (long k = 0; k < kAdds; ++k) {
    x += y;
    asm volatile("" : "+x"(x));  // keeps the chain scalar and in order
  }
  const double s = Seconds(start);
  asm volatile("" : : "x"(x));
  return s * 1e9 / kAdds;
}

#if defined(__x86_64__) && defined(__GNUC__)
// Twelve independent chains of 256-bit FMAs, in registers: more work in flight than the FMA
// units take (latency 4 or 5 cycles, two units), so the time is their throughput, and what a
// sibling hardware thread leaves of it.
__attribute__((target("avx2,fma"))) double VectorFmaNs() {
  constexpr long kRounds = 400'000;
  const __m256d m = _mm256_set1_pd(1.0 - 1e-12), c = _mm256_set1_pd(1e-12);
  __m256d a0 = _mm256_set1_pd(1.00), a1 = _mm256_set1_pd(1.01), a2 = _mm256_set1_pd(1.02),
          a3 = _mm256_set1_pd(1.03), a4 = _mm256_set1_pd(1.04), a5 = _mm256_set1_pd(1.05),
          a6 = _mm256_set1_pd(1.06), a7 = _mm256_set1_pd(1.07), a8 = _mm256_set1_pd(1.08),
          a9 = _mm256_set1_pd(1.09), a10 = _mm256_set1_pd(1.10), a11 = _mm256_set1_pd(1.11);
  const auto start = Clock::now();
  for (long r = 0; r < kRounds; ++r) {
    a0 = _mm256_fmadd_pd(a0, m, c), a1 = _mm256_fmadd_pd(a1, m, c);
    a2 = _mm256_fmadd_pd(a2, m, c), a3 = _mm256_fmadd_pd(a3, m, c);
    a4 = _mm256_fmadd_pd(a4, m, c), a5 = _mm256_fmadd_pd(a5, m, c);
    a6 = _mm256_fmadd_pd(a6, m, c), a7 = _mm256_fmadd_pd(a7, m, c);
    a8 = _mm256_fmadd_pd(a8, m, c), a9 = _mm256_fmadd_pd(a9, m, c);
    a10 = _mm256_fmadd_pd(a10, m, c), a11 = _mm256_fmadd_pd(a11, m, c);
  }
  const double s = Seconds(start);
  const __m256d sum = _mm256_add_pd(
      _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(a0, a1), _mm256_add_pd(a2, a3)),
                    _mm256_add_pd(_mm256_add_pd(a4, a5), _mm256_add_pd(a6, a7))),
      _mm256_add_pd(_mm256_add_pd(a8, a9), _mm256_add_pd(a10, a11)));
  asm volatile("" : : "x"(sum));  // the chains are used: not removed
  return s * 1e9 / (12.0 * kRounds);
}
#endif

std::string AllowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return "";
  std::ostringstream out;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (!CPU_ISSET(c, &set)) continue;
    int last = c;
    while (last + 1 < CPU_SETSIZE && CPU_ISSET(last + 1, &set)) ++last;
    if (out.tellp() > 0) out << ",";
    out << c;
    if (last > c) out << "-" << last;
    c = last;
  }
  return out.str();
}

}  // namespace

Json CoreProbe::ToJson() const {
  Json j{{"cpu", cpu}, {"allowed_cpus", allowed_cpus}, {"scalar_add_ns", scalar_add_ns}};
  j["vector_fma_ns"] = vector_fma_ns > 0 ? Json(vector_fma_ns) : Json(nullptr);
  j["cpu_kind"] = kind.ToJson();
  return j;
}

CoreProbe ProbeCore() {
  CoreProbe probe;
  probe.allowed_cpus = AllowedCpus();
  // Best of three short repeats (~10 ms each): the probe describes the core, not an interrupt.
  double scalar = 1e300, vector = 1e300;
  bool fma = false;
#if defined(__x86_64__) && defined(__GNUC__)
  __builtin_cpu_init();
  fma = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#endif
  for (int r = 0; r < 3; ++r) {
    scalar = std::min(scalar, ScalarAddNs());
#if defined(__x86_64__) && defined(__GNUC__)
    if (fma) vector = std::min(vector, VectorFmaNs());
#endif
  }
  probe.scalar_add_ns = scalar;
  probe.vector_fma_ns = vector < 1e300 ? vector : 0.0;
  probe.cpu = sched_getcpu();
  probe.kind = DescribeCpu(probe.cpu);
  return probe;
}

}  // namespace mpdem::engine
