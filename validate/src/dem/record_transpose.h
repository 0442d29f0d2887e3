// AVX-512 transposes between the DEM's grain records (grain_record.h) and vectors with one
// grain per lane: 8 records in, one vector per field out (and back for the position record),
// with one vector load per record instead of a scalar load per field. Used by the pair passes
// (records of the pairs' grains, by index) and by pass 3's per-grain loops (consecutive grains).
#pragma once

#include <cstdint>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

namespace mpdem::validate::dem::detail {

// GCC 12's AVX-512 intrinsics pass _mm512_undefined_pd() as the unused merge source, which its
// -Wmaybe-uninitialized reports as uninitialised (a false positive, GCC bug 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
// 8 position records (x, y, z, r) -> 4 vectors of 8 lanes.
__attribute__((target("avx512f"), always_inline)) inline void Transpose8x4(const double* base,
                                                                           const std::int64_t* idx,
                                                                           __m512d& f0, __m512d& f1,
                                                                           __m512d& f2,
                                                                           __m512d& f3) {
  __m512d q[4];  // records j and j + 4 in the two halves
  for (int j = 0; j < 4; ++j)
    q[j] = _mm512_insertf64x4(_mm512_zextpd256_pd512(_mm256_loadu_pd(base + 4 * idx[j])),
                              _mm256_loadu_pd(base + 4 * idx[j + 4]), 1);
  const __m512d q0 = q[0], q1 = q[1], q2 = q[2], q3 = q[3];
  const __m512d t0 = _mm512_unpacklo_pd(q0, q1), t1 = _mm512_unpackhi_pd(q0, q1);
  const __m512d t2 = _mm512_unpacklo_pd(q2, q3), t3 = _mm512_unpackhi_pd(q2, q3);
  const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  f0 = _mm512_permutex2var_pd(t0, lo, t2);
  f2 = _mm512_permutex2var_pd(t0, hi, t2);
  f1 = _mm512_permutex2var_pd(t1, lo, t3);
  f3 = _mm512_permutex2var_pd(t1, hi, t3);
}
// An 8 x 8 transpose in registers (its own inverse): r[j] row j -> f[k] column k.
__attribute__((target("avx512f"), always_inline)) inline void Transpose8x8Registers(
    const __m512d r[8], __m512d f[8]) {
  __m512d t[8];
  for (int j = 0; j < 4; ++j) {
    t[2 * j] = _mm512_unpacklo_pd(r[2 * j], r[2 * j + 1]);      // fields 0 2 4 6 of rows 2j, 2j+1
    t[2 * j + 1] = _mm512_unpackhi_pd(r[2 * j], r[2 * j + 1]);  // fields 1 3 5 7
  }
  const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  // s: rows 0-3 (from t0..t3) and rows 4-7 (t4..t7); fields (0,4) (2,6) (1,5) (3,7).
  const __m512d s0 = _mm512_permutex2var_pd(t[0], lo, t[2]),
                s1 = _mm512_permutex2var_pd(t[0], hi, t[2]);
  const __m512d s2 = _mm512_permutex2var_pd(t[1], lo, t[3]),
                s3 = _mm512_permutex2var_pd(t[1], hi, t[3]);
  const __m512d s4 = _mm512_permutex2var_pd(t[4], lo, t[6]),
                s5 = _mm512_permutex2var_pd(t[4], hi, t[6]);
  const __m512d s6 = _mm512_permutex2var_pd(t[5], lo, t[7]),
                s7 = _mm512_permutex2var_pd(t[5], hi, t[7]);
  const __m512i lo4 = _mm512_set_epi64(11, 10, 9, 8, 3, 2, 1, 0);
  const __m512i hi4 = _mm512_set_epi64(15, 14, 13, 12, 7, 6, 5, 4);
  f[0] = _mm512_permutex2var_pd(s0, lo4, s4);
  f[4] = _mm512_permutex2var_pd(s0, hi4, s4);
  f[2] = _mm512_permutex2var_pd(s1, lo4, s5);
  f[6] = _mm512_permutex2var_pd(s1, hi4, s5);
  f[1] = _mm512_permutex2var_pd(s2, lo4, s6);
  f[5] = _mm512_permutex2var_pd(s2, hi4, s6);
  f[3] = _mm512_permutex2var_pd(s3, lo4, s7);
  f[7] = _mm512_permutex2var_pd(s3, hi4, s7);
}
// 8 motion records (8 doubles each; sums records alike) -> 8 vectors of 8 lanes.
__attribute__((target("avx512f"), always_inline)) inline void Transpose8x8(const double* base,
                                                                           const std::int64_t* idx,
                                                                           __m512d f[8]) {
  __m512d r[8];
  for (int j = 0; j < 8; ++j) r[j] = _mm512_loadu_pd(base + 8 * idx[j]);
  Transpose8x8Registers(r, f);
}
// 4 vectors of 8 lanes (x, y, z, r of grains 0..7) -> the 8 position records at base
// (consecutive grains): Transpose8x4's inverse for records stored one after the other.
__attribute__((target("avx512f"), always_inline)) inline void StorePositions8(
    double* base, __m512d f0, __m512d f1, __m512d f2, __m512d f3) {
  const __m512d t0 = _mm512_unpacklo_pd(f0, f1),
                t1 = _mm512_unpackhi_pd(f0, f1);  // x y of even, odd
  const __m512d t2 = _mm512_unpacklo_pd(f2, f3), t3 = _mm512_unpackhi_pd(f2, f3);  // z r
  const __m512i lo = _mm512_set_epi64(11, 10, 3, 2, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 13, 12, 5, 4);
  const __m512d u0 = _mm512_permutex2var_pd(t0, lo, t2);  // records 0, 2
  const __m512d u1 = _mm512_permutex2var_pd(t1, lo, t3);  // records 1, 3
  const __m512d u2 = _mm512_permutex2var_pd(t0, hi, t2);  // records 4, 6
  const __m512d u3 = _mm512_permutex2var_pd(t1, hi, t3);  // records 5, 7
  _mm512_storeu_pd(base + 0, _mm512_shuffle_f64x2(u0, u1, 0x44));
  _mm512_storeu_pd(base + 8, _mm512_shuffle_f64x2(u0, u1, 0xEE));
  _mm512_storeu_pd(base + 16, _mm512_shuffle_f64x2(u2, u3, 0x44));
  _mm512_storeu_pd(base + 24, _mm512_shuffle_f64x2(u2, u3, 0xEE));
}
#pragma GCC diagnostic pop

}  // namespace mpdem::validate::dem::detail
#endif
