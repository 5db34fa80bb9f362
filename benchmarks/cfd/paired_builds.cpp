// SPDX-License-Identifier: GPL-3.0-or-later
// Two builds of the gas solver in one process, stepped alternately (benchmarks/cfd/paired_builds.py).
//
// On a shared host the load changes within seconds, so builds timed in separate processes, one
// after the other, differ by more than a kernel change does. Here both builds load the same
// state and take PISO steps in turn, in alternating order, and each step's phase times (CPU
// time of the thread) are paired with the other build's step taken next to it: the median of the
// per-pair ratios cancels a load that changes more slowly than a step.
//
// Compiled three times: as build A and as build B (each with its own sources and with
// -Dpowderstream=ps_A / ps_B, -DPAIRED_TAG=A / B, so the two copies of the solver do not collide),
// and once with -DPAIRED_MAIN as the driver that links both.
//   paired STATE.bin|cavity:N ROUNDS  ->  one JSON line
#ifndef PAIRED_MAIN

#define PAIRED_CAT2(a, b) a##b
#define PAIRED_CAT(a, b) PAIRED_CAT2(a, b)

// (the stand-alone driver's main under a name of this build)
#define main PAIRED_CAT(kernels_main_, PAIRED_TAG)
#include "kernels_simd.cpp"
#undef main

// the case (a state file of kernels_simd.py, or "cavity:N"), on the coupled steps' path, after the
// driver's two warm-up steps
extern "C" void* PAIRED_CAT(paired_load_, PAIRED_TAG)(const char* what) {
  const std::string w = what;
  double dt = 0.0;
  Flow* f = w.rfind("cavity:", 0) == 0 ? new Flow(cavity(std::atoi(w.c_str() + 7))) : new Flow(load_state(what, &dt));
  f->force_on = true;
  for (int s = 0; s < 2; ++s) f->step(0.0);
  return f;
}

// one PISO step; out: CPU seconds of the momentum sweeps, the pressure solves, their V-cycles,
// the corrections and the whole step
extern "C" void PAIRED_CAT(paired_step_, PAIRED_TAG)(void* p, double* out) {
  Flow* f = static_cast<Flow*>(p);
  f->reset_times();
  f->step(0.0);
  out[0] = f->times.momentum;
  out[1] = f->times.pressure;
  out[2] = f->poisson.times.vcycle;
  out[3] = f->times.correct;
  out[4] = f->times.total;
}

extern "C" unsigned long long PAIRED_CAT(paired_hash_, PAIRED_TAG)(void* p) {
  Flow* f = static_cast<Flow*>(p);
  std::uint64_t h = 1469598103934665603ull;
  for (int c = 0; c < 3; ++c) h = fnv(f->vel[c].data(), f->vel[c].size() * sizeof(double), h);
  return fnv(f->p.data(), f->p.size() * sizeof(double), h);
}

#else

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <vector>

extern "C" {
void* paired_load_A(const char*);
void paired_step_A(void*, double*);
unsigned long long paired_hash_A(void*);
void* paired_load_B(const char*);
void paired_step_B(void*, double*);
unsigned long long paired_hash_B(void*);
}

namespace {
double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s STATE.bin|cavity:N ROUNDS\n", argv[0]);
    return 2;
  }
  const int rounds = std::atoi(argv[2]);
  void* a = paired_load_A(argv[1]);
  void* b = paired_load_B(argv[1]);
  constexpr int kPhases = 5;
  const char* names[kPhases] = {"momentum", "pressure", "vcycle", "correct", "total"};
  std::vector<double> ta[kPhases], tb[kPhases], q[kPhases];
  for (int r = 0; r < rounds; ++r) {
    double x[kPhases], y[kPhases];
    if (r & 1) {  // alternate which build steps first
      paired_step_B(b, y);
      paired_step_A(a, x);
    } else {
      paired_step_A(a, x);
      paired_step_B(b, y);
    }
    for (int m = 0; m < kPhases; ++m) {
      ta[m].push_back(x[m]);
      tb[m].push_back(y[m]);
      q[m].push_back(x[m] / y[m]);
    }
  }
  std::printf("{\"rounds\": %d, \"same_bits\": %s", rounds, paired_hash_A(a) == paired_hash_B(b) ? "true" : "false");
  for (int m = 0; m < kPhases; ++m)
    std::printf(", \"%s\": {\"a_min\": %.6e, \"b_min\": %.6e, \"a_median\": %.6e, \"b_median\": %.6e, "
                "\"ratio_median\": %.4f, \"ratio_p25\": %.4f, \"ratio_p75\": %.4f}",
                names[m], quantile(ta[m], 0.0), quantile(tb[m], 0.0), quantile(ta[m], 0.5),
                quantile(tb[m], 0.5), quantile(q[m], 0.5), quantile(q[m], 0.25), quantile(q[m], 0.75));
  std::printf("}\n");
  return 0;
}

#endif
