// SPDX-License-Identifier: GPL-3.0-or-later
// A barrier for a fixed team of threads that spins for a bounded time, then sleeps.
//
// Why not `omp barrier`: its wait follows the process's OpenMP settings, a spin count whose time
// depends on the CPU (the package's default) or the user's OMP_WAIT_POLICY=PASSIVE, under which a
// waiting thread goes to sleep at once, and waking it costs tens of microseconds in a VM - several
// times per DEM step of ~1 ms. This one spins up to kSpin [s] (the usual imbalance of a step's
// phases), then sleeps on a futex (std::atomic::wait); so the time it can burn per wait is
// bounded, whatever the load and the settings.
#pragma once
#include <atomic>
#include <chrono>
#include <cstdint>

namespace powderstream {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

class SpinBarrier {
 public:
  static constexpr double kSpin = 50e-6;  // [s]

  explicit SpinBarrier(int n) : n_(n) {}

  // Returns when all n threads have called it (release/acquire: what a thread wrote before
  // is visible to every thread after).
  void wait() {
    const uint32_t g = gen_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
      count_.store(0, std::memory_order_relaxed);
      gen_.store(g + 1, std::memory_order_release);
      gen_.notify_all();  // (no system call when no thread sleeps)
      return;
    }
    using clock = std::chrono::steady_clock;
    const auto end = clock::now() + std::chrono::duration<double>(kSpin);
    for (int i = 1;; ++i) {
      if (gen_.load(std::memory_order_acquire) != g) return;
      cpu_relax();
      if ((i & 63) == 0 && clock::now() > end) break;
    }
    for (uint32_t now = gen_.load(std::memory_order_acquire); now == g;
         now = gen_.load(std::memory_order_acquire))
      gen_.wait(g, std::memory_order_acquire);
  }

 private:
  const int n_;
  std::atomic<int> count_{0};
  std::atomic<uint32_t> gen_{0};
};

}  // namespace powderstream
