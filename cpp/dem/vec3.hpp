// SPDX-License-Identifier: GPL-3.0-or-later
// A minimal 3-vector for the DEM kernels.
//
// Why a local type and not Eigen: the kernels work on structure-of-arrays storage and only
// need a handful of inlined operations on values gathered from those arrays; a plain
// aggregate keeps the generated code transparent (no expression templates, no aliasing
// surprises) and lets the compiler keep everything in registers.
#pragma once
#include <cmath>

#include "common/blend.hpp"

namespace powderstream::dem {

struct Vec3 {
  double x = 0.0, y = 0.0, z = 0.0;
};

inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
inline Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
inline Vec3& operator+=(Vec3& a, Vec3 b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }
inline Vec3& operator-=(Vec3& a, Vec3 b) { a.x -= b.x; a.y -= b.y; a.z -= b.z; return a; }
inline Vec3& operator*=(Vec3& a, double s) { a.x *= s; a.y *= s; a.z *= s; return a; }
inline double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double norm2(Vec3 a) { return dot(a, a); }
inline double norm(Vec3 a) { return std::sqrt(dot(a, a)); }
// c ? a : b component by component, without a branch (blend)
inline Vec3 select(bool c, Vec3 a, Vec3 b) {
  return {blend(c, a.x, b.x), blend(c, a.y, b.y), blend(c, a.z, b.z)};
}

}  // namespace powderstream::dem
