// The widest SIMD level this CPU runs, for the DEM kernel's per-ISA code (the clones of
// pair_forces.cpp, grain_law.cpp and wall_forces.cpp, vector_pow.cpp's pow). Checked
// once per process, never from the thread count, so every thread and every run on this machine
// uses the same code.
#pragma once

namespace mpdem::validate::dem::detail {

enum class SimdLevel { kBaseline = 0, kAvx2 = 1, kAvx512 = 2 };

inline SimdLevel CpuSimdLevel() {
#if defined(__x86_64__) && defined(__GNUC__)
  static const SimdLevel level = [] {
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f")) return SimdLevel::kAvx512;
    if (__builtin_cpu_supports("avx2")) return SimdLevel::kAvx2;
    return SimdLevel::kBaseline;
  }();
  return level;
#else
  return SimdLevel::kBaseline;
#endif
}

}  // namespace mpdem::validate::dem::detail

// The table of a kernel's clones by variant (0 baseline, 1 AVX2, 2 AVX-512): the functions
// NAMEBaseline, NAMEAvx2 and NAMEAvx512; off x86-64 only NAMEBaseline exists and stands in.
#if defined(__x86_64__) && defined(__GNUC__)
#define MPDEM_SIMD_CLONES(name) {name##Baseline, name##Avx2, name##Avx512}
#else
#define MPDEM_SIMD_CLONES(name) {name##Baseline, name##Baseline, name##Baseline}
#endif
