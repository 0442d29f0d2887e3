// VectorPow: libmvec SIMD pow over the array in place, non-positive lanes masked out.
#include "mpdem/validate/vector_pow.h"

#include <cmath>

#include "cpu_simd.h"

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
  switch (detail::CpuSimdLevel()) {
    case detail::SimdLevel::kAvx512: return Backend::kAvx512;
    case detail::SimdLevel::kAvx2: return Backend::kAvx2;
    case detail::SimdLevel::kBaseline: break;
  }
#endif
  return Backend::kScalar;
}

const Backend kBackend = Detect();

#ifdef MPDEM_VECTOR_POW
// In place, a vector at a time: lanes with x <= 0 (and the lanes past n) go into pow as 1 and
// keep their x, so every positive entry gets exactly the lane-wise libmvec result (no packing).
__attribute__((target("avx512f"))) void Pow8(double* x, int n, double p) {
  const __m512d pv = _mm512_set1_pd(p), one = _mm512_set1_pd(1.0), zero = _mm512_setzero_pd();
  for (int k = 0; k < n; k += 8) {
    const __mmask8 in = n - k >= 8 ? __mmask8(0xFF) : __mmask8((1u << (n - k)) - 1u);
    const __m512d v = _mm512_maskz_loadu_pd(in, x + k);
    const __mmask8 positive = _mm512_cmp_pd_mask(v, zero, _CMP_GT_OQ);
    if (positive == 0) continue;  // nothing to raise (e.g. padding rows of pass 1)
    const __m512d y = _ZGVeN8vv_pow(_mm512_mask_blend_pd(positive, one, v), pv);
    _mm512_mask_storeu_pd(x + k, positive, y);
  }
}
__attribute__((target("avx2"))) void Pow4(double* x, int n, double p) {
  const __m256d pv = _mm256_set1_pd(p), one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
  int k = 0;
  for (; k + 4 <= n; k += 4) {
    const __m256d v = _mm256_loadu_pd(x + k);
    const __m256d positive = _mm256_cmp_pd(v, zero, _CMP_GT_OQ);
    if (_mm256_movemask_pd(positive) == 0) continue;
    const __m256d y = _ZGVdN4vv_pow(_mm256_blendv_pd(one, v, positive), pv);
    _mm256_storeu_pd(x + k, _mm256_blendv_pd(v, y, positive));
  }
  if (k < n) {
    alignas(32) double tail[4] = {1.0, 1.0, 1.0, 1.0};
    for (int j = k; j < n; ++j) tail[j - k] = x[j] > 0.0 ? x[j] : 1.0;
    _mm256_store_pd(tail, _ZGVdN4vv_pow(_mm256_load_pd(tail), pv));
    for (int j = k; j < n; ++j)
      if (x[j] > 0.0) x[j] = tail[j - k];
  }
}
#endif

}  // namespace

std::string VectorPowBackend() {
  return kBackend == Backend::kAvx512 ? "avx512" : kBackend == Backend::kAvx2 ? "avx2" : "scalar";
}

void VectorPow::operator()(double* x, int n, double p) const {
#ifdef MPDEM_VECTOR_POW
  if (kBackend == Backend::kAvx512) {
    Pow8(x, n, p);
    return;
  }
  if (kBackend == Backend::kAvx2) {
    Pow4(x, n, p);
    return;
  }
#endif
  for (int k = 0; k < n; ++k)
    if (x[k] > 0.0) x[k] = std::pow(x[k], p);
}

}  // namespace mpdem::validate::dem
