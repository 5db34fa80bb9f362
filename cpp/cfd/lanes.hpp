// SPDX-License-Identifier: GPL-3.0-or-later
// Lane-wise helpers of the gas solver's row kernels: sums in an order that does not depend on
// the vector width, and a select that vectorises without 512-bit masks.
//
// `#pragma omp simd reduction(+ : s)` lets the compiler keep one partial sum per vector lane and
// add them up at the end: 2 partial sums on the SSE2 build, 4 on AVX2, 8 on AVX-512, so the same
// row gave different last bits on each instruction set. Here every sum has kSumLanes = 8 partial
// sums fixed by the source (element i goes to partial sum i % 8 of its block of 8, the tail into
// the first ones), added in a fixed tree at the end: every build adds the same numbers in the
// same order (with -ffp-contract=off), whatever its vector width; 8 lanes fill one AVX-512
// vector, two AVX2 vectors, four SSE2/NEON vectors.
#pragma once

#include <bit>
#include <cstdint>

namespace powderstream::cfd {

// c ? a : b for doubles as a bit blend, (a & m) | (b & ~m) with m all ones where c: exactly one
// of the two values, bit for bit. Why not `c ? a : b`: GCC (12) sinks a value used only by the
// select into its branch, and with -ftrapping-math (the default) it will not execute a
// floating-point operation of a branch unconditionally, so the loop keeps its branch and stays
// scalar ("control flow in loop") unless masked AVX-512 operations can run it. The blend uses
// both values on every lane: nothing to sink, and it vectorises on AVX2, AVX-512 and NEON.
// The x86 baseline path (SSE2 without AVX) keeps the plain select: there GCC leaves most of these
// loops scalar (2 lanes do not pay), and a scalar bit blend goes through the integer registers,
// which made the baseline sweep 1.8x slower than with branches (benchmarks/cfd/results/
// kernels_simd.md). Either form gives the same value, so every path gives the same bits.
inline __attribute__((always_inline)) double blend(bool c, double a, double b) {
#if defined(__x86_64__) && !defined(__AVX__)
  return c ? a : b;
#else
  const std::uint64_t m = 0 - static_cast<std::uint64_t>(c);
  return std::bit_cast<double>((std::bit_cast<std::uint64_t>(a) & m) |
                               (std::bit_cast<std::uint64_t>(b) & ~m));
#endif
}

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
