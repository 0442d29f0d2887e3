// Batched x^p for the DEM's pass 1: the pow_batch backend of law::ComputeGrainState.
//
// The multipoint law needs eta^p for every contact of every grain, and std::pow (~14 ns) was
// most of the DEM step. This evaluates the positive entries of a grain's eta array with the
// SIMD pow of glibc's libmvec (_ZGVeN8vv_pow on AVX-512, _ZGVdN4vv_pow on AVX2: within 1 ulp
// of std::pow, and bitwise identical to each other on the inputs tested), so the law is the
// same function to rounding. Without libmvec or AVX2 it falls back to std::pow (ScalarPow).
// The choice is made once per process from the CPU, never from the thread count, so results
// stay bitwise identical for any number of threads.
#pragma once

#include <string>

namespace mpdem::validate::dem {

struct VectorPow {
  // x[k] <- x[k]^p where x[k] > 0, zeros stay zero (the contract of law::ScalarPow).
  void operator()(double* x, int n, double p) const;
};

// "avx512", "avx2" or "scalar": the evaluator VectorPow uses on this machine.
std::string VectorPowBackend();

}  // namespace mpdem::validate::dem
