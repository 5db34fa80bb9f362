// SPDX-License-Identifier: GPL-3.0-or-later
// Lane-wise helpers of the gas solver's row kernels: sums in an order that does not depend on
// the vector width (and blend(), common/blend.hpp, the select that vectorises without 512-bit
// masks).
//
// `#pragma omp simd reduction(+ : s)` lets the compiler keep one partial sum per vector lane and
// add them up at the end: 2 partial sums on the SSE2 build, 4 on AVX2, 8 on AVX-512, so the same
// row gave different last bits on each instruction set. Here every sum has kSumLanes = 8 partial
// sums fixed by the source (element i goes to partial sum i % 8 of its block of 8, the tail into
// the first ones), added in a fixed tree at the end: every build adds the same numbers in the
// same order (with -ffp-contract=off), whatever its vector width; 8 lanes fill one AVX-512
// vector, two AVX2 vectors, four SSE2/NEON vectors.
#pragma once

#include <cstdint>

#include "common/blend.hpp"  // blend(): the select of the row kernels

namespace powderstream::cfd {

constexpr int kSumLanes = 8;

// Eight partial sums of one quantity.
struct LaneSum {
  double s[kSumLanes] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  // the fixed tree ((0+4)+(2+6))+((1+5)+(3+7)): the lanes' pairs first, as a vector halving
  double total() const {
    return ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]));
  }
};

// body(i, l) for i = 0..n-1, l = i % 8 within each full block of 8 and l = i - (start of the
// tail) in the tail: body adds its terms into the partial sums s[l] of its LaneSum objects
// (and may store per-element results). The block loop is vectorised lane-wise (the partial sums
// stay in registers); a body must not depend on another element's result.
template <class Body>
inline __attribute__((always_inline)) void lane_loop(int n, Body&& body) {
  int i0 = 0;
  for (; i0 + kSumLanes <= n; i0 += kSumLanes) {
#pragma omp simd
    for (int l = 0; l < kSumLanes; ++l) body(i0 + l, l);
  }
  for (int l = 0; i0 + l < n; ++l) body(i0 + l, l);
}

// The sum of v[0..n) in the fixed order of lane_loop. The solvers' reductions store one partial
// sum per grid row and add the rows with this: the same bits on any thread count, since the
// rows, not the threads, decide the order.
inline double sum_in_order(const double* __restrict v, long n) {
  LaneSum s;
  lane_loop(static_cast<int>(n), [&](int i, int l) { s.s[l] += v[i]; });
  return s.total();
}

}  // namespace powderstream::cfd
