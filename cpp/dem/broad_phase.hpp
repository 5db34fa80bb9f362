// SPDX-License-Identifier: GPL-3.0-or-later
// The broad phases: a cell list over the occupied cells (the global mode's Verlet list) and a
// sort and sweep along the stream (the multi-rate look-ahead). Their pair and box visitors are
// templates, defined here so that the stepping code inlines them.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "dem/vec3.hpp"

namespace powderstream::dem {

// Uniform cell list over the occupied cells only: particles sorted by the linear key
// (iz, iy, ix) of their cell, ties by index (a unique, deterministic order). Memory ~ particles,
// not domain volume (most cells of a dilute stream are empty); buffers are reused.
//  * for_each_pair: every pair of particles in the same or adjacent cells, once, by a merge
//    join over the sorted keys (half stencil: the same x-row and four rows above; one
//    monotone pointer per row, no hashing): O(particles + cells).
//  * visit: particles in the cells overlapping a box (hash from key to cell, built lazily).
// The cell size is rounded up to a 2^(1/8) ladder and the origin to a multiple of it, so that
// from one build to the next the cells rarely change and the previous order is nearly sorted:
// it is re-sorted by insertion (O(n) when nearly sorted; std::sort beyond a budget).
// Rows are padded by 2 cells in x and y so that ix - 1 or iy - 1 never aliases another row.
class CellGrid {
 public:
  void build(const double* x, const double* y, const double* z, std::size_t n, double cell);
  template <class F>
  void for_each_pair(F&& f) const { for_each_pair(f, 0, ckey_.size()); }
  // the pairs that for_each_pair finds from the cells [c0, c1) of the key order (the pair's
  // first particle in one of them, the other in the same or a later cell)
  template <class F>
  void for_each_pair(F&& f, std::size_t c0, std::size_t c1) const;
  // the first cell whose particles come at or after the k-th in cell order (a split of the
  // cells into ranges of about equal particle counts)
  std::size_t cell_at(int32_t k) const {
    return std::size_t(std::lower_bound(cstart_.begin(), cstart_.end() - 1, k) - cstart_.begin());
  }
  template <class F>
  void visit(Vec3 lo, Vec3 hi, F&& f) const;
  double cell() const { return cell_; }
  // The particles in cell order: order()[k] is the index of the k-th. After the caller has
  // renumbered its particles in this order, renumbered() makes the grid refer to the new
  // indices (which are then in cell order themselves).
  const std::vector<int32_t>& order() const { return order_; }
  void renumbered();

 private:
  int64_t lookup(uint64_t key) const;
  void build_hash() const;
  double cell_ = 1, inv_ = 1, ox_ = 0, oy_ = 0, oz_ = 0;
  int64_t nx_ = 0, ny_ = 0, nz_ = 0;  // padded row lengths (nx_, ny_) and layers
  int64_t ix0_ = 0, iy0_ = 0, iz0_ = 0;
  std::vector<std::pair<uint64_t, int32_t>> kv_;
  std::vector<int32_t> order_;
  std::vector<uint64_t> ckey_;
  std::vector<int32_t> cstart_;  // size ncells + 1
  mutable std::vector<int32_t> table_;
  mutable bool hashed_ = false;
  mutable uint64_t mask_ = 0;
  mutable int shift_ = 0;
};

// Sort and sweep along one axis (the longest extent of the particle cloud), for the
// multi-rate look-ahead of a dilute stream: the cell list above finds ~1 particle per occupied
// cell there and spends its time on cell bookkeeping, while a sweep over coordinates sorted
// along the stream touches only the particles within the cut-off of that coordinate (a few),
// from contiguous arrays. The previous order is re-sorted by insertion (O(n) when nearly
// sorted, as from one interval to the next; std::sort beyond a budget); ties by index, so
// the order is unique.
class Sweep {
 public:
  void build(const double* x, const double* y, const double* z, std::size_t n);
  // every pair with |dx|, |dy|, |dz| < cut, once (f(i, j) with particle indices)
  template <class F>
  void for_each_pair(double cut, F&& f) const;
  // every particle in the box [lo, hi]
  template <class F>
  void visit(Vec3 lo, Vec3 hi, F&& f) const;

 private:
  int axis_ = 2;
  std::vector<int32_t> order_;
  std::vector<double> s_, u_, w_;  // sorted coordinate (the sweep axis) and the other two
  std::vector<uint8_t> seen_;
};

template <class F>
void CellGrid::for_each_pair(F&& f, std::size_t c0, std::size_t c1) const {
  const std::size_t nc = ckey_.size();
  if (c0 >= c1) return;
  // key offsets of the rows searched from a cell: same row, (dy, dz) = (1, 0), (-1, 1),
  // (0, 1), (1, 1); each row searched over ix - 1 .. ix + 1. Together with "later cells only"
  // in the same row these are the 13 half-stencil neighbours.
  const int64_t layer = nx_ * ny_;
  const int64_t offs[5] = {0, nx_, layer - nx_, layer, layer + nx_};
  std::size_t ptr[5];  // per row: the first cell at or after the row's start (monotone in c)
  for (int r = 0; r < 5; ++r) {
    const int64_t lo = int64_t(ckey_[c0]) + offs[r] - (r == 0 ? -1 : 1);
    ptr[r] = std::size_t(std::lower_bound(ckey_.begin(), ckey_.end(), lo,
                                          [](uint64_t a, int64_t b) { return int64_t(a) < b; }) -
                         ckey_.begin());
  }
  for (std::size_t c = c0; c < c1; ++c) {
    const int64_t k = int64_t(ckey_[c]);
    const int32_t c0 = cstart_[c], c1 = cstart_[c + 1];
    for (int32_t a = c0; a < c1; ++a)  // pairs inside the cell
      for (int32_t b = a + 1; b < c1; ++b) f(order_[a], order_[b]);
    for (int r = 0; r < 5; ++r) {
      const int64_t lo = k + offs[r] - (r == 0 ? -1 : 1), hi = k + offs[r] + 1;
      std::size_t& p = ptr[r];
      while (p < nc && int64_t(ckey_[p]) < lo) ++p;
      for (std::size_t q = p; q < nc && int64_t(ckey_[q]) <= hi; ++q)
        for (int32_t a = c0; a < c1; ++a)
          for (int32_t b = cstart_[q]; b < cstart_[q + 1]; ++b) f(order_[a], order_[b]);
    }
  }
}

template <class F>
void CellGrid::visit(Vec3 lo, Vec3 hi, F&& f) const {
  if (ckey_.empty()) return;
  if (!hashed_) build_hash();
  auto rng = [&](double a, double b, double o, int64_t nmax, int64_t& i0, int64_t& i1) {
    const double fa = std::floor((a - o) * inv_), fb = std::floor((b - o) * inv_);
    i0 = int64_t(std::max(fa, 0.0));
    i1 = int64_t(std::min(fb, double(nmax - 1)));
  };
  int64_t x0, x1, y0, y1, z0, z1;
  rng(lo.x, hi.x, ox_, nx_ - 2, x0, x1);
  rng(lo.y, hi.y, oy_, ny_ - 2, y0, y1);
  rng(lo.z, hi.z, oz_, nz_, z0, z1);
  if (x1 < x0 || y1 < y0 || z1 < z0) return;
  const double span = double(x1 - x0 + 1) * double(y1 - y0 + 1) * double(z1 - z0 + 1);
  if (span > double(ckey_.size())) {
    // a query box wider than the occupied cells: scan those instead of hashing empty ones
    // (the same cells, in the same key order)
    for (std::size_t c = 0; c < ckey_.size(); ++c) {
      const int64_t k = int64_t(ckey_[c]);
      const int64_t ix = k % nx_, iy = (k / nx_) % ny_, iz = k / (nx_ * ny_);
      if (ix < x0 || ix > x1 || iy < y0 || iy > y1 || iz < z0 || iz > z1) continue;
      for (int32_t q = cstart_[c]; q < cstart_[c + 1]; ++q) f(order_[q]);
    }
    return;
  }
  for (int64_t iz = z0; iz <= z1; ++iz)
    for (int64_t iy = y0; iy <= y1; ++iy)
      for (int64_t ix = x0; ix <= x1; ++ix) {
        const int64_t c = lookup(uint64_t(ix + nx_ * (iy + ny_ * iz)));
        if (c < 0) continue;
        for (int32_t k = cstart_[c]; k < cstart_[c + 1]; ++k) f(order_[k]);
      }
}

template <class F>
void Sweep::for_each_pair(double cut, F&& f) const {
  const std::size_t n = s_.size();
  for (std::size_t a = 0; a < n; ++a) {
    const double sa = s_[a] + cut, ua = u_[a], wa = w_[a];
    for (std::size_t b = a + 1; b < n && s_[b] < sa; ++b)
      if (std::abs(u_[b] - ua) < cut && std::abs(w_[b] - wa) < cut) f(order_[a], order_[b]);
  }
}

template <class F>
void Sweep::visit(Vec3 lo, Vec3 hi, F&& f) const {
  const double l[3] = {lo.x, lo.y, lo.z}, h[3] = {hi.x, hi.y, hi.z};
  const int a = axis_, b = (axis_ + 1) % 3, c = (axis_ + 2) % 3;
  std::size_t k = std::size_t(std::lower_bound(s_.begin(), s_.end(), l[a]) - s_.begin());
  for (; k < s_.size() && s_[k] <= h[a]; ++k)
    if (u_[k] >= l[b] && u_[k] <= h[b] && w_[k] >= l[c] && w_[k] <= h[c]) f(order_[k]);
}

}  // namespace powderstream::dem
