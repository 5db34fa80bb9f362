// SPDX-License-Identifier: GPL-3.0-or-later
// Particle storage: the spheres as a structure of arrays. Capacity grows geometrically on
// insertion (no allocation in a time step); removal swaps the last particle into the hole and
// keeps the stable `id`.
#pragma once
#include <cstdint>
#include <vector>

#include "dem/vec3.hpp"

namespace powderstream::dem {

// Structure of arrays of the spheres.
struct Particles {
  std::vector<double> px, py, pz;  // position [m]
  std::vector<double> vx, vy, vz;  // velocity [m/s]
  std::vector<double> wx, wy, wz;  // angular velocity [rad/s]
  std::vector<double> ax, ay, az;  // contact acceleration F_c/m of the last force evaluation [m/s^2]
  std::vector<double> bx, by, bz;  // contact angular acceleration T_c/I [rad/s^2]
  std::vector<double> ex, ey, ez;  // external force (coupling: drag) [N]
  std::vector<double> rad, mass, invm, invI;  // [m], [kg], [1/kg], [1/(kg m^2)]
  std::vector<int32_t> mat, ncoll, nwall, slot;  // material, collision counters, plane slot
  std::vector<int64_t> id;
  std::size_t size() const { return id.size(); }
  void push(int64_t pid, Vec3 x, Vec3 v, Vec3 w, double r, double m, int material, int32_t s);
  void swap_remove(std::size_t i);
  // renumber: the particle at new index k is the one at old index order[k] (a permutation)
  void permute(const std::vector<int32_t>& order);
  void reserve(std::size_t n);
};

}  // namespace powderstream::dem
