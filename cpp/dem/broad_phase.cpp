// SPDX-License-Identifier: GPL-3.0-or-later
// The broad phases (see broad_phase.hpp): building the cell list and the sweep order.
#include "dem/broad_phase.hpp"

namespace powderstream::dem {

void CellGrid::build(const double* x, const double* y, const double* z, std::size_t n,
                     double cell) {
  // cell size on a 2^(1/8) ladder, origin on the cell lattice (stable cells between builds)
  cell_ = std::exp2(std::ceil(8.0 * std::log2(cell)) / 8.0);
  inv_ = 1.0 / cell_;
  hashed_ = false;
  ckey_.clear();
  cstart_.clear();
  if (n == 0) {
    order_.clear();
    cstart_.push_back(0);
    return;
  }
  double lo[3] = {x[0], y[0], z[0]}, hi[3] = {x[0], y[0], z[0]};
  for (std::size_t i = 1; i < n; ++i) {
    lo[0] = std::min(lo[0], x[i]); hi[0] = std::max(hi[0], x[i]);
    lo[1] = std::min(lo[1], y[i]); hi[1] = std::max(hi[1], y[i]);
    lo[2] = std::min(lo[2], z[i]); hi[2] = std::max(hi[2], z[i]);
  }
  ix0_ = int64_t(std::floor(lo[0] * inv_));
  iy0_ = int64_t(std::floor(lo[1] * inv_));
  iz0_ = int64_t(std::floor(lo[2] * inv_));
  ox_ = double(ix0_) * cell_;
  oy_ = double(iy0_) * cell_;
  oz_ = double(iz0_) * cell_;
  nx_ = int64_t((hi[0] - ox_) * inv_) + 3;  // + 2 padding cells
  ny_ = int64_t((hi[1] - oy_) * inv_) + 3;
  nz_ = int64_t((hi[2] - oz_) * inv_) + 1;
  auto key = [&](std::size_t i) {
    const int64_t ix = std::clamp<int64_t>(int64_t((x[i] - ox_) * inv_), 0, nx_ - 3);
    const int64_t iy = std::clamp<int64_t>(int64_t((y[i] - oy_) * inv_), 0, ny_ - 3);
    const int64_t iz = std::clamp<int64_t>(int64_t((z[i] - oz_) * inv_), 0, nz_ - 1);
    return uint64_t(ix + nx_ * (iy + ny_ * iz));
  };
  // previous order as the starting permutation (indices >= n dropped, new ones appended)
  kv_.clear();
  std::vector<uint8_t> seen(n, 0);
  for (const int32_t i : order_)
    if (std::size_t(i) < n && !seen[i]) { kv_.push_back({key(i), i}); seen[i] = 1; }
  for (std::size_t i = 0; i < n; ++i)
    if (!seen[i]) kv_.push_back({key(i), int32_t(i)});
  std::size_t moves = 0;
  const std::size_t budget = 16 * n + 64;
  bool sorted = true;
  for (std::size_t a = 1; a < kv_.size() && sorted; ++a) {
    const auto cur = kv_[a];
    std::size_t b = a;
    while (b > 0 && cur < kv_[b - 1]) {
      kv_[b] = kv_[b - 1];
      --b;
      if (++moves > budget) { sorted = false; break; }
    }
    kv_[b] = cur;
  }
  if (!sorted) std::sort(kv_.begin(), kv_.end());
  order_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    order_[i] = kv_[i].second;
    if (i == 0 || kv_[i].first != kv_[i - 1].first) {
      ckey_.push_back(kv_[i].first);
      cstart_.push_back(int32_t(i));
    }
  }
  cstart_.push_back(int32_t(n));
}

void CellGrid::renumbered() {
  for (std::size_t k = 0; k < order_.size(); ++k) {
    order_[k] = int32_t(k);
    kv_[k].second = int32_t(k);
  }
}

void CellGrid::build_hash() const {
  std::size_t cap = 16;
  shift_ = 60;
  while (cap < 2 * ckey_.size()) { cap <<= 1; --shift_; }
  mask_ = cap - 1;
  table_.assign(cap, -1);
  for (std::size_t c = 0; c < ckey_.size(); ++c) {
    uint64_t hsh = (ckey_[c] * 0x9E3779B97F4A7C15ull) >> shift_;
    while (table_[hsh & mask_] >= 0) ++hsh;
    table_[hsh & mask_] = int32_t(c);
  }
  hashed_ = true;
}

int64_t CellGrid::lookup(uint64_t key) const {
  uint64_t hsh = (key * 0x9E3779B97F4A7C15ull) >> shift_;
  while (true) {
    const int32_t c = table_[hsh & mask_];
    if (c < 0) return -1;
    if (ckey_[c] == key) return c;
    ++hsh;
  }
}

void Sweep::build(const double* x, const double* y, const double* z, std::size_t n) {
  s_.resize(n);
  u_.resize(n);
  w_.resize(n);
  if (n == 0) {
    order_.clear();
    return;
  }
  double lo[3] = {x[0], y[0], z[0]}, hi[3] = {x[0], y[0], z[0]};
  for (std::size_t i = 1; i < n; ++i) {
    lo[0] = std::min(lo[0], x[i]); hi[0] = std::max(hi[0], x[i]);
    lo[1] = std::min(lo[1], y[i]); hi[1] = std::max(hi[1], y[i]);
    lo[2] = std::min(lo[2], z[i]); hi[2] = std::max(hi[2], z[i]);
  }
  int ax = 0;
  for (int k = 1; k < 3; ++k)
    if (hi[k] - lo[k] > hi[ax] - lo[ax]) ax = k;
  const double* c[3] = {x, y, z};
  const double* a = c[ax];
  if (ax != axis_) order_.clear();  // another axis: the old order is no help
  axis_ = ax;
  // previous order as the starting permutation (indices >= n dropped, new ones appended)
  seen_.assign(n, 0);
  std::size_t m = 0;
  for (std::size_t k = 0; k < order_.size(); ++k) {
    const int32_t i = order_[k];
    if (std::size_t(i) < n && !seen_[i]) { order_[m++] = i; seen_[i] = 1; }
  }
  order_.resize(m);
  for (std::size_t i = 0; i < n; ++i)
    if (!seen_[i]) order_.push_back(int32_t(i));
  auto less = [&](int32_t p, int32_t q) { return a[p] < a[q] || (a[p] == a[q] && p < q); };
  std::size_t moves = 0;
  const std::size_t budget = 16 * n + 64;
  bool sorted = true;
  for (std::size_t k = 1; k < n && sorted; ++k) {
    const int32_t cur = order_[k];
    std::size_t b = k;
    while (b > 0 && less(cur, order_[b - 1])) {
      order_[b] = order_[b - 1];
      --b;
      if (++moves > budget) { sorted = false; break; }
    }
    order_[b] = cur;
  }
  if (!sorted) std::sort(order_.begin(), order_.end(), less);
  const double* cu = c[(ax + 1) % 3];
  const double* cw = c[(ax + 2) % 3];
  for (std::size_t k = 0; k < n; ++k) {
    const int32_t i = order_[k];
    s_[k] = a[i];
    u_[k] = cu[i];
    w_[k] = cw[i];
  }
}

}  // namespace powderstream::dem
