// SPDX-License-Identifier: GPL-3.0-or-later
// A stand-alone driver of the DEM core (the product's cpp/dem sources, no Python) for the check
// that every instruction set gives the same bits (benchmarks/cfd/aarch64_bits.py,
// tests/test_aarch64_bits.py): a dense bed of steel spheres with Hertz-Mindlin contacts,
// friction and damping, contacts opening and closing, in the global mode; prints the number of
// particles and a hash of the end state as JSON.
//
//   dense_bed_bits [n_per_side = 16] [steps = 300]
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "dem/system.hpp"

using powderstream::dem::LawKind;
using powderstream::dem::Material;
using powderstream::dem::System;
using powderstream::dem::Vec3;

namespace {
// A 64-bit generator defined by its arithmetic (xorshift64*, Vigna 2016): the same numbers on
// every platform, where std::uniform_real_distribution is left to the library.
struct Random {
  uint64_t s;
  double uniform() {  // [0, 1)
    s ^= s >> 12;
    s ^= s << 25;
    s ^= s >> 27;
    return double((s * 2685821657736338717ULL) >> 11) * 0x1p-53;
  }
};

// FNV-1a over the bytes of the arrays
uint64_t hash_bytes(uint64_t h, const void* p, std::size_t n) {
  const auto* b = static_cast<const unsigned char*>(p);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ULL;
  return h;
}
}  // namespace

int main(int argc, char** argv) {
  const int m = argc > 1 ? std::atoi(argv[1]) : 16;
  const int steps = argc > 2 ? std::atoi(argv[2]) : 300;
  const double r = 37.5e-6;       // [m]
  const double a = 2.0 * r * 0.996;  // [m] lattice spacing: overlaps of 0.4 % of the diameter
  const std::size_t n = std::size_t(m) * m * m;
  Random rng{0x9E3779B97F4A7C15ULL};
  std::vector<double> pos(3 * n), vel(3 * n), omega(3 * n, 0.0), rad(n, r);
  std::vector<int32_t> mat(n, 0);
  for (int k = 0; k < m; ++k)
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) {
        const std::size_t q = (std::size_t(k) * m + j) * m + i;
        const double jit = 0.002 * r;  // [m] so that the contacts differ
        pos[3 * q] = r + a * i + jit * (rng.uniform() - 0.5);
        pos[3 * q + 1] = r + a * j + jit * (rng.uniform() - 0.5);
        pos[3 * q + 2] = r + a * k + jit * (rng.uniform() - 0.5);
        for (int c = 0; c < 3; ++c) vel[3 * q + c] = 0.4 * (rng.uniform() - 0.5);  // [m/s]
      }
  System s(LawKind::HertzMindlin, Vec3{0.0, 0.0, -2e4}, 1.0);
  // steel: density, Young's modulus, Poisson ratio, friction, restitution
  s.add_material(Material{7800.0, 200e9, 0.3, 0.4, 0.5});
  s.set_stepping(2e-9, 100, 5e-6, 0.05);
  s.add_plane(Vec3{0, 0, 0}, Vec3{0, 0, 1}, 0, false, "floor");
  s.add_plane(Vec3{0, 0, 0}, Vec3{1, 0, 0}, 0, false, "side");
  s.add_spheres(n, pos.data(), vel.data(), omega.data(), rad.data(), mat.data());
  s.advance_steps(steps, false);
  const auto& p = s.particles();
  uint64_t h = 1469598103934665603ULL;
  for (const std::vector<double>* v : {&p.px, &p.py, &p.pz, &p.vx, &p.vy, &p.vz, &p.wx, &p.wy, &p.wz})
    h = hash_bytes(h, v->data(), v->size() * sizeof(double));
  h = hash_bytes(h, p.id.data(), p.id.size() * sizeof(int64_t));
  const std::size_t events = s.collisions.size(), wall = s.wall_events.size();
  h = hash_bytes(h, &events, sizeof events);
  std::printf("{\"particles\": %zu, \"collisions\": %zu, \"wall_collisions\": %zu, \"hash\": \"%016llx\"}\n",
              n, events, wall, static_cast<unsigned long long>(h));
  return 0;
}
