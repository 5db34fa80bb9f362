// SPDX-License-Identifier: GPL-3.0-or-later
// A select of doubles that vectorises without 512-bit masks, shared by the gas solver's row
// kernels and the DEM's batched contact pass.
#pragma once

#include <bit>
#include <cstdint>

namespace powderstream {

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

// The same for floats (the pressure solver's single-precision V-cycle).
inline __attribute__((always_inline)) float blend(bool c, float a, float b) {
#if defined(__x86_64__) && !defined(__AVX__)
  return c ? a : b;
#else
  const std::uint32_t m = 0u - static_cast<std::uint32_t>(c);
  return std::bit_cast<float>((std::bit_cast<std::uint32_t>(a) & m) |
                              (std::bit_cast<std::uint32_t>(b) & ~m));
#endif
}

}  // namespace powderstream
