// SPDX-License-Identifier: GPL-3.0-or-later
// Thread-count control shared by all solver layers.
//
// Why: DESIGN section 2 requires bit-identical results for the same case, seed and thread
// count. Every parallel loop in the core uses static OpenMP schedules, so the thread count
// set here (and nothing else) decides how work is split.
#pragma once
#include <omp.h>

namespace powderstream {

inline int max_threads() { return omp_get_max_threads(); }

inline void set_threads(int n) {
  if (n > 0) omp_set_num_threads(n);
}

}  // namespace powderstream
