// SPDX-License-Identifier: GPL-3.0-or-later
// TRIAL (commit of 14 Dec 2026, reverted in the next commit; benchmarks/coupling/results_exchange.md,
// "The exchange and the deposit in one parallel region"): the exchange and the "cell" deposit of
// its particles in one OpenMP region (exchange_deposit in this commit's cpp/coupling/exchange.hpp:
// phase A per block = the exchange, the host cells, the coefficients and the block's sum of
// deposited forces; phase B after a barrier = each thread adds the particles whose host cell lies
// in its z-slab, in index order, so the body force has the same bits for any thread count), and
// the same region without the exchange (deposit_parallel), against the kernels of the record
// (exchange(), clear_touched(), deposit() on one thread). Wall time, ns per particle per call,
// best of 5 sittings of 2e6/N calls, two passes. Checks that the body force and the forces are
// the same bits as the one-thread path and prints the relative difference of the deposited sum
// (summed per block here, so equal to round-off).
//
//   g++ -std=c++20 -O3 -march=native -fno-math-errno -mprefer-vector-width=512 -fopenmp -Icpp
//       benchmarks/coupling/fused_deposit_trial.cpp -o /tmp/fused_deposit_trial   (one line)
//   for t in 1 2; do for a in "10000 stream" "100000 stream" "10000 random"; do
//     OMP_NUM_THREADS=$t /tmp/fused_deposit_trial $a; done; done
#include <time.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

#include <omp.h>

#include "coupling/exchange.hpp"

using namespace powderstream;
using namespace powderstream::coupling;



int main(int argc, char** argv) {
  const std::size_t n = argc > 1 ? std::strtoul(argv[1], nullptr, 10) : 10000;
  const bool random = argc > 2 && std::strcmp(argv[2], "random") == 0;
  const int nx = 72, ny = 72, nz = 104;
  const double h = 0.25e-3;
  std::vector<double> xf(nx + 1), yf(ny + 1), zf(nz + 1);
  for (int i = 0; i <= nx; ++i) xf[i] = -9e-3 + i * h;
  for (int i = 0; i <= ny; ++i) yf[i] = -9e-3 + i * h;
  for (int i = 0; i <= nz; ++i) zf[i] = -6e-3 + i * h;
  cfd::Axis ax(xf, false), ay(yf, false), az(zf, false);
  const int sides[6] = {1, 1, 1, 1, 1, 1};
  Mesh mesh(ax, ay, az, sides, nullptr);
  std::mt19937_64 g(1);
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::vector<double> u(static_cast<std::size_t>(nz) * ny * (nx + 1)),
      v(static_cast<std::size_t>(nz) * (ny + 1) * nx), w(static_cast<std::size_t>(nz + 1) * ny * nx);
  for (auto& a : u) a = N(g);
  for (auto& a : v) a = N(g);
  for (auto& a : w) a = 10.0 + N(g);
  std::vector<double> pos(3 * n), vel(3 * n), d(n), F(3 * n), re(n), uf(3 * n), val(n);
  std::vector<double> zs(n);
  for (auto& z : zs) z = 20e-3 * U(g);
  std::sort(zs.begin(), zs.end(), std::greater<>());
  for (std::size_t q = 0; q < n; ++q) {
    if (random) {
      pos[3 * q] = -9e-3 + 18e-3 * U(g);
      pos[3 * q + 1] = -9e-3 + 18e-3 * U(g);
      pos[3 * q + 2] = -6e-3 + 26e-3 * U(g);
    } else {  // as bench_exchange.py's stream_positions
      const double z = zs[q], phi = 2.0 * std::numbers::pi * static_cast<int>(3 * U(g)) / 3.0;
      const double r = 5.6e-3 * (1.0 - z / 12e-3), sig = 0.3e-3 + 0.03 * z;
      pos[3 * q] = r * std::cos(phi) + sig * N(g);
      pos[3 * q + 1] = r * std::sin(phi) + sig * N(g);
      pos[3 * q + 2] = z;
    }
    for (int a = 0; a < 3; ++a) vel[3 * q + a] = N(g) + (a == 2 ? 5.0 : 0.0);
    d[q] = 45e-6 + 61e-6 * U(g);
    re[q] = 200.0 * U(g);
  }
  View3 U3{u.data(), (nx + 1) * ny, nx + 1, 1, nz, ny, nx + 1};
  View3 V3{v.data(), (ny + 1) * nx, nx, 1, nz, ny + 1, nx};
  View3 W3{w.data(), ny * nx, nx, 1, nz + 1, ny, nx};
  const int reps = static_cast<int>(std::max<std::size_t>(1, 2000000 / n));
  const ExchangeOut out{F.data(), re.data(), uf.data(), nullptr};
  DepositScratch scr, scr2;
  std::vector<double> bf(3 * static_cast<std::size_t>(nx) * ny * nz), bf2(bf.size()), half(n, 0.5);
  auto wall = [] {
    timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
  };
  auto best = [&](auto&& f) {
    double b = 1e300;
    for (int s = 0; s < 5; ++s) {
      const double t0 = wall();
      for (int r = 0; r < reps; ++r) f();
      b = std::min(b, (wall() - t0) / reps / static_cast<double>(n) * 1e9);
    }
    return b;
  };
  const DragLaw SN = DragLaw::schiller_naumann;
  const double rho = 1.66, mu = 2.23e-5;
  auto ex = [&] { exchange(mesh, U3, V3, W3, n, pos.data(), vel.data(), d.data(), rho, mu, SN, out); };
  auto fused = [&] {
    DepositStats st;
    exchange_deposit(mesh, U3, V3, W3, n, pos.data(), vel.data(), d.data(), rho, mu, SN, out, 0.5, bf2.data(),
                     scr2, st);
  };
  for (int pass = 0; pass < 2; ++pass) {
    const double t_ex = best(ex);
    // one exchange with its deposit: clear, exchange, deposit (the record's kernels) / one region
    const double t_old = best([&] {
      clear_touched(bf.data(), scr);
      ex();
      deposit(mesh, n, pos.data(), F.data(), half.data(), rho, false, bf.data(), scr);
    });
    const double t_new = best(fused);
    // the deposit alone with the clear before it
    const double t_dep_old = best([&] {
      clear_touched(bf.data(), scr);
      deposit(mesh, n, pos.data(), F.data(), half.data(), rho, false, bf.data(), scr);
    });
    const double t_dep_new = best([&] {
      clear_touched(bf2.data(), scr2);
      deposit_parallel(mesh, n, pos.data(), F.data(), half.data(), rho, bf2.data(), scr2);
    });
    // the driver's coupled step: exchange, clear, deposits at the start and end positions
    const double t_step_old = best([&] {
      ex();
      clear_touched(bf.data(), scr);
      deposit(mesh, n, pos.data(), F.data(), half.data(), rho, false, bf.data(), scr);
      deposit(mesh, n, pos.data(), F.data(), half.data(), rho, false, bf.data(), scr);
    });
    const double t_step_new = best([&] {
      fused();
      deposit_parallel(mesh, n, pos.data(), F.data(), half.data(), rho, bf2.data(), scr2);
    });
    // agreement, from a zero body force
    clear_touched(bf.data(), scr);
    clear_touched(bf2.data(), scr2);
    ex();
    const std::vector<double> F0 = F;
    const DepositStats a = deposit(mesh, n, pos.data(), F.data(), half.data(), rho, false, bf.data(), scr);
    DepositStats b;
    exchange_deposit(mesh, U3, V3, W3, n, pos.data(), vel.data(), d.data(), rho, mu, SN, out, 0.5, bf2.data(), scr2, b);
    const bool same = bf == bf2 && F == F0;
    std::printf("{\"particles\": %zu, \"layout\": \"%s\", \"threads\": %d, \"exchange\": %.2f, "
                "\"clear_exchange_deposit\": %.2f, \"exchange_deposit_region\": %.2f, "
                "\"clear_deposit\": %.2f, \"clear_deposit_region\": %.2f, \"step\": %.2f, \"step_regions\": %.2f, "
                "\"same_bits\": %s, \"deposited_rel_diff\": %.3g}\n",
                n, random ? "random" : "stream", omp_get_max_threads(), t_ex, t_old, t_new, t_dep_old,
                t_dep_new, t_step_old, t_step_new, same ? "true" : "false",
                std::fabs(a.deposited[2] - b.deposited[2]) / std::fabs(a.deposited[2]));
  }
}
