// VectorPow: positive entries packed into SIMD lanes, libmvec pow, scattered back.
#include "mpdem/validate/vector_pow.h"

#include <cmath>

#if defined(MPDEM_HAVE_LIBMVEC) && defined(__x86_64__)
#include <immintrin.h>
#define MPDEM_VECTOR_POW 1
extern "C" {
// glibc libmvec, x86_64 vector ABI ('d': AVX2, 4 lanes; 'e': AVX-512, 8 lanes).
__m256d _ZGVdN4vv_pow(__m256d, __m256d);
__m512d _ZGVeN8vv_pow(__m512d, __m512d);
}
#endif

namespace mpdem::validate::dem {
namespace {

enum class Backend { kScalar, kAvx2, kAvx512 };

Backend Detect() {
#ifdef MPDEM_VECTOR_POW
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) return Backend::kAvx512;
  if (__builtin_cpu_supports("avx2")) return Backend::kAvx2;
#endif
  return Backend::kScalar;
}

const Backend kBackend = Detect();

#ifdef MPDEM_VECTOR_POW
// Lanes past the packed values hold 1 (1^p = 1, discarded).
__attribute__((target("avx512f"))) void Pow8(double* v, int count, double p) {
  const __m512d pv = _mm512_set1_pd(p);
  for (int k = 0; k < count; k += 8)
    _mm512_storeu_pd(v + k, _ZGVeN8vv_pow(_mm512_loadu_pd(v + k), pv));
}
__attribute__((target("avx2"))) void Pow4(double* v, int count, double p) {
  const __m256d pv = _mm256_set1_pd(p);
  for (int k = 0; k < count; k += 4)
    _mm256_storeu_pd(v + k, _ZGVdN4vv_pow(_mm256_loadu_pd(v + k), pv));
}
#endif

}  // namespace

std::string VectorPowBackend() {
  return kBackend == Backend::kAvx512 ? "avx512" : kBackend == Backend::kAvx2 ? "avx2" : "scalar";
}

void VectorPow::operator()(double* x, int n, double p) const {
#ifdef MPDEM_VECTOR_POW
  if (kBackend != Backend::kScalar) {
    constexpr int kChunk = 64;  // packed values per call round (a grain has ~10 contacts)
    alignas(64) double packed[kChunk + 8];
    int where[kChunk];
    const int lanes = kBackend == Backend::kAvx512 ? 8 : 4;
    for (int start = 0; start < n;) {
      // Branch-free packing: always write, advance only past positive values.
      int count = 0;
      for (; start < n && count < kChunk; ++start) {
        packed[count] = x[start];
        where[count] = start;
        count += x[start] > 0.0;
      }
      if (count == 0) continue;
      const int padded = (count + lanes - 1) / lanes * lanes;
      for (int k = count; k < padded; ++k) packed[k] = 1.0;
      if (lanes == 8)
        Pow8(packed, padded, p);
      else
        Pow4(packed, padded, p);
      for (int k = 0; k < count; ++k) x[where[k]] = packed[k];
    }
    return;
  }
#endif
  for (int k = 0; k < n; ++k)
    if (x[k] > 0.0) x[k] = std::pow(x[k], p);
}

}  // namespace mpdem::validate::dem
