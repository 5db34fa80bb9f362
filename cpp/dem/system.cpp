// SPDX-License-Identifier: GPL-3.0-or-later
// DEM system: insertion, walls, global and multi-rate stepping, recorders (see system.hpp).
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <sstream>

namespace powderstream::dem {

// ---------------------------------------------------------------------------------------
// Particles
void Particles::push(int64_t pid, Vec3 x, Vec3 v, Vec3 w, double r, double m, int material,
                     int32_t s) {
  px.push_back(x.x); py.push_back(x.y); pz.push_back(x.z);
  vx.push_back(v.x); vy.push_back(v.y); vz.push_back(v.z);
  wx.push_back(w.x); wy.push_back(w.y); wz.push_back(w.z);
  ax.push_back(0); ay.push_back(0); az.push_back(0);
  bx.push_back(0); by.push_back(0); bz.push_back(0);
  ex.push_back(0); ey.push_back(0); ez.push_back(0);
  rad.push_back(r); mass.push_back(m); invm.push_back(1.0 / m);
  invI.push_back(1.0 / (0.4 * m * r * r));  // solid sphere I = 2/5 m r^2
  mat.push_back(material); ncoll.push_back(0); nwall.push_back(0); slot.push_back(s);
  id.push_back(pid);
}

void Particles::reserve(std::size_t n) {
  for (auto* v : {&px, &py, &pz, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &bx, &by, &bz,
                  &ex, &ey, &ez, &rad, &mass, &invm, &invI})
    v->reserve(n);
  for (auto* v : {&mat, &ncoll, &nwall, &slot}) v->reserve(n);
  id.reserve(n);
}

void Particles::swap_remove(std::size_t i) {
  const std::size_t last = id.size() - 1;
  auto mv = [&](auto& v) {
    v[i] = v[last];
    v.pop_back();
  };
  for (auto* v : {&px, &py, &pz, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &bx, &by, &bz,
                  &ex, &ey, &ez, &rad, &mass, &invm, &invI})
    mv(*v);
  for (auto* v : {&mat, &ncoll, &nwall, &slot}) mv(*v);
  mv(id);
}

// ---------------------------------------------------------------------------------------
// Walls
double Wall::distance(Vec3 x, Vec3* n, double* gmag) const {
  if (kind == Plane) {
    if (n) *n = normal;
    if (gmag) *gmag = 1.0;
    return dot(x - point, normal);
  }
  // Trilinear interpolation of the sampled signed distance. Outside the sampled box the
  // value at the nearest box point plus the distance to the box: a 1-Lipschitz extension
  // that keeps the look-ahead bound valid.
  const double lx = (nx - 1) * hx, ly = (ny - 1) * hy, lz = (nz - 1) * hz;
  Vec3 q = x - origin;
  Vec3 c{std::clamp(q.x, 0.0, lx), std::clamp(q.y, 0.0, ly), std::clamp(q.z, 0.0, lz)};
  const double extra = norm(q - c);
  const double u = c.x / hx, v = c.y / hy, w = c.z / hz;
  const int i = std::min(int(u), nx - 2), j = std::min(int(v), ny - 2), k = std::min(int(w), nz - 2);
  const double fx = u - i, fy = v - j, fz = w - k;
  auto at = [&](int a, int b, int cc) { return values[(std::size_t(a) * ny + b) * nz + cc]; };
  const double c000 = at(i, j, k), c100 = at(i + 1, j, k), c010 = at(i, j + 1, k),
               c110 = at(i + 1, j + 1, k), c001 = at(i, j, k + 1), c101 = at(i + 1, j, k + 1),
               c011 = at(i, j + 1, k + 1), c111 = at(i + 1, j + 1, k + 1);
  const double c00 = c000 + fx * (c100 - c000), c10 = c010 + fx * (c110 - c010);
  const double c01 = c001 + fx * (c101 - c001), c11 = c011 + fx * (c111 - c011);
  const double c0 = c00 + fy * (c10 - c00), c1 = c01 + fy * (c11 - c01);
  const double val = c0 + fz * (c1 - c0);
  if (n) {
    const double gx = ((c100 - c000) * (1 - fy) * (1 - fz) + (c110 - c010) * fy * (1 - fz) +
                       (c101 - c001) * (1 - fy) * fz + (c111 - c011) * fy * fz) / hx;
    const double gy = ((c010 - c000) * (1 - fx) * (1 - fz) + (c110 - c100) * fx * (1 - fz) +
                       (c011 - c001) * (1 - fx) * fz + (c111 - c101) * fx * fz) / hy;
    const double gz = (c1 - c0) / hz;
    Vec3 gr{gx, gy, gz};
    const double gm = norm(gr);
    *n = gm > 0 ? (1.0 / gm) * gr : Vec3{0, 0, 1};
    if (gmag) *gmag = extra > 0 ? 1.0 : gm;
  }
  return val + extra;
}

double Wall::lower_bound(Vec3 x) const {
  if (kind == Plane) return dot(x - point, normal);
  const double lx = (nx - 1) * hx, ly = (ny - 1) * hy, lz = (nz - 1) * hz;
  const Vec3 q = x - origin;
  double m = -std::numeric_limits<double>::infinity();
  bool out = false;
  if (q.x < 0) { m = std::max(m, face_min[0]); out = true; }
  if (q.x > lx) { m = std::max(m, face_min[1]); out = true; }
  if (q.y < 0) { m = std::max(m, face_min[2]); out = true; }
  if (q.y > ly) { m = std::max(m, face_min[3]); out = true; }
  if (q.z < 0) { m = std::max(m, face_min[4]); out = true; }
  if (q.z > lz) { m = std::max(m, face_min[5]); out = true; }
  if (!out) return -std::numeric_limits<double>::infinity();
  const Vec3 c{std::clamp(q.x, 0.0, lx), std::clamp(q.y, 0.0, ly), std::clamp(q.z, 0.0, lz)};
  return norm(q - c) + m;
}

// ---------------------------------------------------------------------------------------
// Cell grid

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

template <class F>
void CellGrid::for_each_pair(F&& f) const {
  const std::size_t nc = ckey_.size();
  // key offsets of the rows searched from a cell: same row, (dy, dz) = (1, 0), (-1, 1),
  // (0, 1), (1, 1); each row searched over ix - 1 .. ix + 1. Together with "later cells only"
  // in the same row these are the 13 half-stencil neighbours.
  const int64_t layer = nx_ * ny_;
  const int64_t offs[5] = {0, nx_, layer - nx_, layer, layer + nx_};
  std::size_t ptr[5] = {0, 0, 0, 0, 0};
  for (std::size_t c = 0; c < nc; ++c) {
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

// ---------------------------------------------------------------------------------------
// Sort and sweep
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

// ---------------------------------------------------------------------------------------
// System set-up
System::System(LawKind law, Vec3 gravity, double shear_ratio)
    : law_(law), g_(gravity), shear_ratio_(shear_ratio), removed_by_(6, 0) {}

int System::add_material(const Material& m) {
  mats_.push_back(m);
  tables_dirty_ = true;
  return int(mats_.size()) - 1;
}

void System::update_pair_tables() {
  if (!tables_dirty_) return;
  const std::size_t nm = mats_.size();
  table_.assign(nm * nm, PairTable{});
  for (std::size_t a = 0; a < nm; ++a)
    for (std::size_t b = a; b < nm; ++b) {
      if (mats_[a].rigid() && mats_[b].rigid()) continue;
      const Material& A = mats_[a].rigid() ? mats_[b] : mats_[a];
      const Material& B = mats_[a].rigid() ? mats_[a] : mats_[b];
      table_[a * nm + b] = make_pair_table(A, B);
      table_[b * nm + a] = table_[a * nm + b];
    }
  tables_dirty_ = false;
}

int System::add_plane(Vec3 point, Vec3 normal, int material, bool absorbing,
                      const std::string& name) {
  if (walls_.size() >= 4000) throw std::invalid_argument("too many walls");
  Wall w;
  w.kind = Wall::Plane;
  w.name = name;
  w.material = material;
  w.absorbing = absorbing;
  w.point = point;
  const double nn = norm(normal);
  if (!(nn > 0)) throw std::invalid_argument("plane normal must be non-zero");
  w.normal = (1.0 / nn) * normal;
  w.lipschitz = 1.0;
  walls_.push_back(std::move(w));
  removed_by_.push_back(0);
  lists_valid_ = false;
  return int(walls_.size()) - 1;
}

int System::add_sdf(Vec3 origin, Vec3 spacing, int nx, int ny, int nz, std::vector<double> values,
                    int material, bool absorbing, const std::string& name) {
  if (nx < 2 || ny < 2 || nz < 2) throw std::invalid_argument("SDF grid needs >= 2 nodes per axis");
  if (values.size() != std::size_t(nx) * ny * nz) throw std::invalid_argument("SDF size mismatch");
  Wall w;
  w.kind = Wall::Sdf;
  w.name = name;
  w.material = material;
  w.absorbing = absorbing;
  w.origin = origin;
  w.hx = spacing.x; w.hy = spacing.y; w.hz = spacing.z;
  w.nx = nx; w.ny = ny; w.nz = nz;
  w.values = std::move(values);
  w.lipschitz = std::sqrt(3.0);
  for (double& f : w.face_min) f = std::numeric_limits<double>::infinity();
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        const double v = w.values[(std::size_t(i) * ny + j) * nz + k];
        if (i == 0) w.face_min[0] = std::min(w.face_min[0], v);
        if (i == nx - 1) w.face_min[1] = std::min(w.face_min[1], v);
        if (j == 0) w.face_min[2] = std::min(w.face_min[2], v);
        if (j == ny - 1) w.face_min[3] = std::min(w.face_min[3], v);
        if (k == 0) w.face_min[4] = std::min(w.face_min[4], v);
        if (k == nz - 1) w.face_min[5] = std::min(w.face_min[5], v);
      }
  walls_.push_back(std::move(w));
  removed_by_.push_back(0);
  lists_valid_ = false;
  return int(walls_.size()) - 1;
}

void System::set_box(Vec3 lo, Vec3 hi) {
  has_box_ = true;
  box_lo_ = lo;
  box_hi_ = hi;
}

void System::set_planes(std::vector<double> z) {
  std::sort(z.begin(), z.end());
  planes_ = std::move(z);
  for (std::size_t i = 0; i < p_.size(); ++i) p_.slot[i] = slot_of(p_.pz[i], false);
}

void System::set_stepping(double h, int64_t nflight, double skin, double max_overlap) {
  if (!(h > 0) || nflight < 1 || !(skin > 0) || !(max_overlap > 0))
    throw std::invalid_argument("invalid stepping parameters");
  h_ = h;
  nflight_ = nflight;
  skin_ = skin;
  max_overlap_ = max_overlap;
  lists_valid_ = false;
}

int32_t System::slot_of(double z, bool strict) const {
  // number of planes below z (strict) or at or below z
  auto it = strict ? std::lower_bound(planes_.begin(), planes_.end(), z)
                   : std::upper_bound(planes_.begin(), planes_.end(), z);
  return int32_t(it - planes_.begin());
}

std::vector<int64_t> System::add_spheres(std::size_t n, const double* pos, const double* vel,
                                         const double* omega, const double* radius,
                                         const int32_t* material) {
  std::vector<int64_t> ids(n);
  p_.reserve(p_.size() + n);
  for (std::size_t k = 0; k < n; ++k) {
    const int m = material[k];
    if (m < 0 || std::size_t(m) >= mats_.size() || mats_[m].rigid())
      throw std::invalid_argument("invalid particle material index");
    const double r = radius[k];
    const double mass = mats_[m].density * (4.0 / 3.0) * M_PI * r * r * r;
    const Vec3 x{pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]};
    p_.push(next_id_, x, {vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]},
            {omega[3 * k], omega[3 * k + 1], omega[3 * k + 2]}, r, mass, m, slot_of(x.z, false));
    ids[k] = next_id_++;
  }
  injected_ += int64_t(n);
  stats_.inserted += int64_t(n);
  lists_valid_ = false;
  return ids;
}

void System::schedule(std::size_t n, const double* t, const double* pos, const double* vel,
                      const double* radius, const int32_t* material) {
  // compact the consumed head, then append and keep the remainder sorted by time
  pend_.erase(pend_.begin(), pend_.begin() + std::ptrdiff_t(pend_next_));
  pend_next_ = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const int m = material[k];
    if (m < 0 || std::size_t(m) >= mats_.size() || mats_[m].rigid())
      throw std::invalid_argument("invalid particle material index");
    pend_.push_back({t[k], {pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]},
                     {vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]}, radius[k], m});
  }
  std::stable_sort(pend_.begin(), pend_.end(),
                   [](const Pending& a, const Pending& b) { return a.t < b.t; });
}

double System::next_pending_time() const {
  return pend_next_ < pend_.size() ? pend_[pend_next_].t : std::numeric_limits<double>::infinity();
}

void System::set_external_force(std::size_t n, const double* f) {
  if (n != p_.size()) throw std::invalid_argument("external force array must have one row per particle");
  for (std::size_t i = 0; i < n; ++i) {
    p_.ex[i] = f[3 * i];
    p_.ey[i] = f[3 * i + 1];
    p_.ez[i] = f[3 * i + 2];
  }
}

// ---------------------------------------------------------------------------------------
// Diagnostics
double System::kinetic_energy() const {
  double e = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    e += 0.5 * p_.mass[i] * (p_.vx[i] * p_.vx[i] + p_.vy[i] * p_.vy[i] + p_.vz[i] * p_.vz[i]);
    e += 0.5 / p_.invI[i] * (p_.wx[i] * p_.wx[i] + p_.wy[i] * p_.wy[i] + p_.wz[i] * p_.wz[i]);
  }
  return e;
}

Vec3 System::momentum() const {
  Vec3 m;
  for (std::size_t i = 0; i < p_.size(); ++i)
    m += p_.mass[i] * Vec3{p_.vx[i], p_.vy[i], p_.vz[i]};
  return m;
}

template <LawKind L>
double System::stored_energy_pair(int32_t i, int32_t j, const Spring& s) const {
  const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
  const double delta = p_.rad[i] + p_.rad[j] - norm(d);
  const std::size_t nm = mats_.size();
  const ContactConst c = pair_const<L>(table_[p_.mat[i] * nm + p_.mat[j]], p_.rad[i], p_.rad[j],
                                       p_.mass[i], p_.mass[j], shear_ratio_);
  return stored_energy<L>(c, delta, s);
}

template <LawKind L>
double System::stored_energy_wall(int32_t i, int32_t w, const Spring& s) const {
  const Vec3 x{p_.px[i], p_.py[i], p_.pz[i]};
  const double delta = p_.rad[i] - walls_[w].distance(x, nullptr);
  const std::size_t nm = mats_.size();
  const ContactConst c = wall_const<L>(table_[p_.mat[i] * nm + walls_[w].material], p_.rad[i],
                                       p_.mass[i], shear_ratio_);
  return stored_energy<L>(c, delta, s);
}

double System::contact_energy() const {
  std::unordered_map<int64_t, int32_t> at;
  for (std::size_t i = 0; i < p_.size(); ++i) at[p_.id[i]] = int32_t(i);
  double e = 0;
  for (const auto& [key, s] : pp_hist_) {
    const int32_t i = at.at(int64_t(key >> 32)), j = at.at(int64_t(key & 0xffffffffull));
    e += law_ == LawKind::Linear ? stored_energy_pair<LawKind::Linear>(i, j, s)
                                 : stored_energy_pair<LawKind::HertzMindlin>(i, j, s);
  }
  for (const auto& [key, s] : pw_hist_) {
    const int32_t i = at.at(int64_t(key >> 12)), w = int32_t(key & 0xfffull);
    e += law_ == LawKind::Linear ? stored_energy_wall<LawKind::Linear>(i, w, s)
                                 : stored_energy_wall<LawKind::HertzMindlin>(i, w, s);
  }
  return e;
}

void System::unstable(int64_t step_index, int64_t pid, const std::string& what) const {
  std::ostringstream os;
  os.precision(6);
  os << "DEM run unstable at step " << step_index << " (t = " << double(step_index) * h_
     << " s), particle id " << pid << ": " << what
     << ". Likely cause: the time step is too large for the contact stiffness (reduce "
        "dem.timestep_fraction, or check a dem.reduced_youngs_modulus / material "
        "youngs_modulus the step was not derived from), or particles inserted overlapping.";
  throw SimulationError(os.str());
}

void System::check_finite() const {
  for (std::size_t i = 0; i < p_.size(); ++i) {
    const double s = p_.px[i] + p_.py[i] + p_.pz[i] + p_.vx[i] + p_.vy[i] + p_.vz[i] + p_.wx[i] +
                     p_.wy[i] + p_.wz[i];
    if (!std::isfinite(s)) unstable(step_, p_.id[i], "non-finite position or velocity (NaN/inf)");
  }
}

// ---------------------------------------------------------------------------------------
// Recorders (read only)
void System::record_crossings(std::vector<Crossing>& out, int32_t i, int32_t s_old, int32_t s_new,
                              Vec3 x0, Vec3 v0, Vec3 a0, double t0, double dt) const {
  // The path over the step is x0 + v0 t + a0 t^2/2 (exact in free flight; the velocity-Verlet
  // drift over a contact step is the same quadratic). Solve for the crossing time of each
  // plane passed, the root in [0, dt] (numerically stable form of the quadratic formula).
  const int32_t k0 = std::min(s_old, s_new), k1 = std::max(s_old, s_new);
  const double z1 = x0.z + dt * (v0.z + 0.5 * dt * a0.z);
  for (int32_t k = k0; k < k1; ++k) {
    const double zp = planes_[k];
    const double A = 0.5 * a0.z, B = v0.z, C = x0.z - zp;
    double t = -1.0;
    if (A != 0.0) {
      const double disc = std::max(B * B - 4.0 * A * C, 0.0);
      const double q = -0.5 * (B + std::copysign(std::sqrt(disc), B));
      const double r1 = q / A, r2 = q != 0.0 ? C / q : r1;
      const double tol = 1e-9 * dt;
      for (double r : {std::min(r1, r2), std::max(r1, r2)})
        if (r >= -tol && r <= dt + tol) { t = r; break; }
    } else if (B != 0.0) {
      t = -C / B;
    }
    if (!(t >= -1e-9 * dt && t <= dt * (1 + 1e-9)))  // fall back to linear interpolation
      t = z1 != x0.z ? dt * (zp - x0.z) / (z1 - x0.z) : 0.0;
    t = std::clamp(t, 0.0, dt);
    Crossing c;
    c.plane = k;
    c.t = t0 + t;
    c.pos = x0 + t * v0 + (0.5 * t * t) * a0;
    c.vel = v0 + t * a0;
    c.radius = p_.rad[i];
    c.ncoll = p_.ncoll[i];
    c.id = p_.id[i];
    out.push_back(c);
  }
}

void System::merge_thread_crossings() {
  for (auto& b : tbuf_) {
    crossings.insert(crossings.end(), b.begin(), b.end());
    b.clear();
  }
}

// ---------------------------------------------------------------------------------------
// Insertion and removal (identical in both stepping modes)
int64_t System::wake_step(double t) const {
  // the first step s with s h >= t (the test insert_pending applies: t <= time())
  const double q = std::ceil(t / h_);
  int64_t s = q > 0 ? int64_t(q) : 0;
  while (s > 0 && double(s - 1) * h_ >= t) --s;
  while (double(s) * h_ < t) ++s;
  return s;
}

int64_t System::next_wake() const {
  return pend_next_ < pend_.size() ? wake_step(pend_[pend_next_].t)
                                   : std::numeric_limits<int64_t>::max();
}

void System::insert_pending() {
  const double t_now = time();
  std::size_t added = 0;
  while (pend_next_ < pend_.size() && pend_[pend_next_].t <= t_now) {
    const Pending& q = pend_[pend_next_++];
    // Exact free flight under gravity from the event time to now: < one contact step h when
    // the particle was scheduled ahead (both modes insert at the entry step, see the file
    // header), longer only where the multi-rate look-ahead has proved that the particle
    // touches nothing on the way (System::pending_cut) or when it was scheduled late. No
    // contact or external force acts on a particle before it is in the system.
    const double d = t_now - q.t;
    Vec3 x = q.pos + d * q.vel + (0.5 * d * d) * g_;
    // Never insert overlapping: an overlap would be released as elastic energy (a spurious
    // kick of order sqrt(k/m) delta, ~100 m/s for 1 um at real stiffness). Two causes remain
    // possible at the entry step: (a) the sampled (trilinear) SDF can read a sphere placed
    // clear of the exact body near a bore rim as overlapping by up to the interpolation error;
    // (b) the injector tests overlaps against the *ballistic* paths of the recent particles,
    // which a collision near the outlet can have changed (and it neglects gravity and the
    // < h to the entry step: ~1e-8 m). The sphere is then moved out along the contact normal
    // to touching distance (+1e-6 r), repeated until it is clear of every particle and wall
    // (a correction of the size of the overlap, counted in the stats); if that does not
    // converge the run stops (the outlet region is jammed).
    bool fixed_wall = false, fixed_pp = false;
    const std::size_t np = p_.size();
    for (int pass = 0;; ++pass) {
      bool moved = false;
      for (const Wall& W : walls_) {
        if (W.absorbing || W.lower_bound(x) >= q.radius) continue;
        for (int it = 0; it < 4; ++it) {
          Vec3 nw;
          const double dist = W.distance(x, &nw);
          if (dist >= q.radius) break;
          x += (q.radius - dist + 1e-6 * q.radius) * nw;
          fixed_wall = moved = true;
        }
      }
      if (pp_contacts_) {
        for (std::size_t j = 0; j < np; ++j) {
          const double dx = x.x - p_.px[j], dy = x.y - p_.py[j], dz = x.z - p_.pz[j];
          const double c = q.radius + p_.rad[j];
          const double d2 = dx * dx + dy * dy + dz * dz;
          if (d2 >= c * c) continue;
          const double dist = std::sqrt(d2);
          const Vec3 n = dist > 0 ? (1.0 / dist) * Vec3{dx, dy, dz} : Vec3{-q.vel.x, -q.vel.y, -q.vel.z};
          x += (c - dist + 1e-6 * q.radius) * ((1.0 / norm(n)) * n);
          fixed_pp = moved = true;
        }
      }
      if (!moved) break;
      if (pass == 16)
        throw SimulationError(
            "insertion at step " + std::to_string(step_) + " (t = " + std::to_string(t_now) +
            " s): the particle scheduled at t = " + std::to_string(q.t) +
            " s overlaps the particles or walls around its entry point and cannot be moved clear "
            "(the outlet region is jammed: reduce the powder mass flow or check the injector)");
    }
    stats_.insertion_wall_fixes += fixed_wall;
    stats_.insertion_particle_fixes += fixed_pp;
    const Vec3 v = q.vel + d * g_;
    const double mass = mats_[q.material].density * (4.0 / 3.0) * M_PI * q.radius * q.radius * q.radius;
    p_.push(next_id_++, x, v, {0, 0, 0}, q.radius, mass, q.material, slot_of(q.pos.z, true));
    const std::size_t i = p_.size() - 1;
    const int32_t s_new = slot_of(x.z, false);
    if (s_new != p_.slot[i]) {
      record_crossings(crossings, int32_t(i), p_.slot[i], s_new, q.pos, q.vel, g_, q.t, d);
      p_.slot[i] = s_new;
    }
    ++added;
  }
  if (added) {
    injected_ += int64_t(added);
    stats_.inserted += int64_t(added);
    lists_valid_ = false;
  }
}

void System::remove_escaped() {
  std::vector<int64_t> gone;
  std::size_t i = 0;
  while (i < p_.size()) {
    const Vec3 x{p_.px[i], p_.py[i], p_.pz[i]};
    int b = -1;
    if (has_box_) {
      if (x.x < box_lo_.x) b = 0;
      else if (x.x > box_hi_.x) b = 1;
      else if (x.y < box_lo_.y) b = 2;
      else if (x.y > box_hi_.y) b = 3;
      else if (x.z < box_lo_.z) b = 4;
      else if (x.z > box_hi_.z) b = 5;
    }
    for (std::size_t w = 0; b < 0 && w < walls_.size(); ++w) {
      const double lim = walls_[w].absorbing ? p_.rad[i] : 0.0;
      if (walls_[w].lower_bound(x) >= lim) continue;  // far from the wall: no evaluation
      const double d = walls_[w].distance(x, nullptr);
      // absorbing wall: removed (deposited) on touching; reflecting wall: only a centre
      // inside the solid (a penetration the contact law failed to stop) is removed.
      if (walls_[w].absorbing ? d < p_.rad[i] : d < 0.0) b = 6 + int(w);
    }
    if (b >= 0) {
      removals.push_back({time(), int32_t(b), p_.id[i], x, {p_.vx[i], p_.vy[i], p_.vz[i]},
                          p_.rad[i], p_.ncoll[i]});
      ++removed_by_[b];
      ++stats_.removed;
      gone.push_back(p_.id[i]);
      p_.swap_remove(i);
    } else {
      ++i;
    }
  }
  if (!gone.empty()) {
    lists_valid_ = false;
    std::sort(gone.begin(), gone.end());
    auto dead = [&](int64_t a) { return std::binary_search(gone.begin(), gone.end(), a); };
    std::erase_if(pp_hist_, [&](const auto& kv) {
      return dead(int64_t(kv.first >> 32)) || dead(int64_t(kv.first & 0xffffffffull));
    });
    std::erase_if(pw_hist_, [&](const auto& kv) { return dead(int64_t(kv.first >> 12)); });
  }
}

// ---------------------------------------------------------------------------------------
// Pair lists and contact history
void System::load_history() {
  std::size_t found = 0;
  for (auto& e : pairs_) {
    e.key = pp_key(p_.id[e.i], p_.id[e.j]);
    auto it = pp_hist_.find(e.key);
    e.active = it != pp_hist_.end();
    e.s = e.active ? it->second : Spring{};
    found += e.active;
  }
  for (auto& e : wpairs_) {
    e.key = pw_key(p_.id[e.i], e.w);
    auto it = pw_hist_.find(e.key);
    e.active = it != pw_hist_.end();
    e.s = e.active ? it->second : Spring{};
    found += e.active;
  }
  // Every open contact must be on a list. A contact can legitimately be missing only when
  // the two bodies separated during the drift just before a Verlet rebuild (the force pass
  // would close it at once): it is closed here. Any other missing contact is an internal
  // error of the look-ahead or of the Verlet skin and stops the run.
  if (found != pp_hist_.size() + pw_hist_.size()) {
    std::unordered_map<int64_t, int32_t> at;
    for (std::size_t i = 0; i < p_.size(); ++i) at[p_.id[i]] = int32_t(i);
    std::unordered_map<uint64_t, int> listed;
    for (const auto& e : pairs_) listed[e.key] = 1;
    std::ostringstream bad;
    std::vector<uint64_t> closed_pp, closed_pw;
    for (const auto& [key, sp] : pp_hist_) {
      if (listed.count(key)) continue;
      const int32_t i = at.at(int64_t(key >> 32)), j = at.at(int64_t(key & 0xffffffffull));
      const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
      if (norm(d) >= p_.rad[i] + p_.rad[j]) closed_pp.push_back(key);
      else bad << " particles " << (key >> 32) << "-" << (key & 0xffffffffull);
    }
    listed.clear();
    for (const auto& e : wpairs_) listed[e.key] = 1;
    for (const auto& [key, sp] : pw_hist_) {
      if (listed.count(key)) continue;
      const int32_t i = at.at(int64_t(key >> 12));
      const int w = int(key & 0xfffull);
      if (walls_[w].distance({p_.px[i], p_.py[i], p_.pz[i]}, nullptr) >= p_.rad[i]) closed_pw.push_back(key);
      else bad << " particle " << (key >> 12) << "-wall " << w;
    }
    if (!bad.str().empty())
      throw SimulationError("internal error at step " + std::to_string(step_) +
                            ": open contact(s) missing from the pair lists (" + bad.str() + ")");
    for (auto k : closed_pp) pp_hist_.erase(k);
    for (auto k : closed_pw) pw_hist_.erase(k);
  }
}

void System::store_history() {
  pp_hist_.clear();
  pw_hist_.clear();
  for (const auto& e : pairs_)
    if (e.active) pp_hist_.emplace(e.key, e.s);
  for (const auto& e : wpairs_)
    if (e.active) pw_hist_.emplace(e.key, e.s);
}

void System::refresh_members() {
  is_member_.assign(p_.size(), 0);
  members_.clear();
  for (const auto& e : pairs_) {
    is_member_[e.i] = 1;
    is_member_[e.j] = 1;
  }
  for (const auto& e : wpairs_) is_member_[e.i] = 1;
  for (std::size_t i = 0; i < p_.size(); ++i)
    if (is_member_[i]) members_.push_back(int32_t(i));
}

void System::rebuild_verlet() {
  // Verlet list with cut-off r_i + r_j + skin: valid while every particle moved less than
  // skin/2 since the build (accumulated bound disp_ on the largest per-step displacement).
  const std::size_t n = p_.size();
  pairs_.clear();
  wpairs_.clear();
  double rmax = 0;
  for (std::size_t i = 0; i < n; ++i) rmax = std::max(rmax, p_.rad[i]);
  if (pp_contacts_) {
    grid_.build(p_.px.data(), p_.py.data(), p_.pz.data(), n, 2 * rmax + skin_);
    grid_.for_each_pair([&](int32_t i, int32_t j) {
      const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
      const double c = p_.rad[i] + p_.rad[j] + skin_;
      if (norm2(d) < c * c) pairs_.push_back({std::min(i, j), std::max(i, j), false, {}, 0});
    });
    std::sort(pairs_.begin(), pairs_.end(), [](const PairEntry& a, const PairEntry& b) {
      return a.i != b.i ? a.i < b.i : a.j < b.j;
    });
  }
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    if (walls_[w].absorbing) continue;
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 xi{p_.px[i], p_.py[i], p_.pz[i]};
      if (walls_[w].lower_bound(xi) - p_.rad[i] >= walls_[w].lipschitz * skin_) continue;
      const double d = walls_[w].distance(xi, nullptr) - p_.rad[i];
      if (d < walls_[w].lipschitz * skin_) wpairs_.push_back({int32_t(i), int32_t(w), false, {}, 0});
    }
  }
  refresh_members();
  load_history();
  disp_ = 0.0;
  lists_valid_ = true;
  ++stats_.rebuilds;
}

// ---------------------------------------------------------------------------------------
// Kernels
void System::kick_drift_all(int64_t step_index) {
  // First half of velocity Verlet for every particle: v += h/2 a(x_n); x += h v.
  // Static partition over threads (deterministic); serial below 8192 particles, where a
  // parallel region costs more than it saves.
  const std::size_t n = p_.size();
  const double h = h_, hh = 0.5 * h_;
  const double t0 = double(step_index) * h_;
  const bool rec = !planes_.empty();
  const int32_t np = int32_t(planes_.size());
  const int nt = n > 8192 ? omp_get_max_threads() : 1;
  if (int(tbuf_.size()) < nt) tbuf_.resize(nt);
  auto body = [&](std::size_t i0, std::size_t i1, std::vector<Crossing>& buf) {
    double vmax2 = 0.0;
    for (std::size_t i = i0; i < i1; ++i) {
      const double im = p_.invm[i];
      const double a0x = g_.x + p_.ex[i] * im + p_.ax[i];
      const double a0y = g_.y + p_.ey[i] * im + p_.ay[i];
      const double a0z = g_.z + p_.ez[i] * im + p_.az[i];
      const double v0x = p_.vx[i], v0y = p_.vy[i], v0z = p_.vz[i];
      const double vhx = v0x + hh * a0x, vhy = v0y + hh * a0y, vhz = v0z + hh * a0z;
      const double x0 = p_.px[i], y0 = p_.py[i], z0 = p_.pz[i];
      p_.vx[i] = vhx; p_.vy[i] = vhy; p_.vz[i] = vhz;
      p_.px[i] = x0 + h * vhx; p_.py[i] = y0 + h * vhy;
      const double z1 = z0 + h * vhz;
      p_.pz[i] = z1;
      vmax2 = std::max(vmax2, vhx * vhx + vhy * vhy + vhz * vhz);
      if (rec) {
        const int32_t s = p_.slot[i];
        if ((s < np && z1 >= planes_[s]) || (s > 0 && z1 < planes_[s - 1])) {
          const int32_t sn = slot_of(z1, false);
          record_crossings(buf, int32_t(i), s, sn, {x0, y0, z0}, {v0x, v0y, v0z}, {a0x, a0y, a0z}, t0, h);
          p_.slot[i] = sn;
        }
      }
    }
    return vmax2;
  };
  double vmax2 = 0.0;
  if (nt == 1) {
    vmax2 = body(0, n, tbuf_[0]);
  } else {
#pragma omp parallel num_threads(nt) reduction(max : vmax2)
    {
      const int t = omp_get_thread_num(), T = omp_get_num_threads();
      const std::size_t i0 = n * t / T, i1 = n * (t + 1) / T;
      vmax2 = std::max(vmax2, body(i0, i1, tbuf_[t]));
    }
  }
  disp_ += h * std::sqrt(vmax2);
  merge_thread_crossings();
}

void System::kick_drift_members(int64_t step_index) {
  const double h = h_, hh = 0.5 * h_;
  const double t0 = double(step_index) * h_;
  const int32_t np = int32_t(planes_.size());
  if (tbuf_.empty()) tbuf_.resize(1);
  for (const int32_t i : members_) {
    const double im = p_.invm[i];
    const Vec3 a0{g_.x + p_.ex[i] * im + p_.ax[i], g_.y + p_.ey[i] * im + p_.ay[i],
                  g_.z + p_.ez[i] * im + p_.az[i]};
    const Vec3 v0{p_.vx[i], p_.vy[i], p_.vz[i]};
    const Vec3 x0{p_.px[i], p_.py[i], p_.pz[i]};
    const Vec3 vh = v0 + hh * a0;
    const Vec3 x1 = x0 + h * vh;
    p_.vx[i] = vh.x; p_.vy[i] = vh.y; p_.vz[i] = vh.z;
    p_.px[i] = x1.x; p_.py[i] = x1.y; p_.pz[i] = x1.z;
    p_.wx[i] += hh * p_.bx[i]; p_.wy[i] += hh * p_.by[i]; p_.wz[i] += hh * p_.bz[i];
    if (np) {
      const int32_t s = p_.slot[i];
      if ((s < np && x1.z >= planes_[s]) || (s > 0 && x1.z < planes_[s - 1])) {
        const int32_t sn = slot_of(x1.z, false);
        record_crossings(crossings, i, s, sn, x0, v0, a0, t0, h);
        p_.slot[i] = sn;
      }
    }
  }
}

void System::kick_members_and_all(bool all) {
  // Second half of velocity Verlet: v += h/2 a(x_{n+1}); the angular velocity only changes
  // for list members (others carry no torque).
  const double hh = 0.5 * h_;
  if (all) {
    const std::size_t n = p_.size();
    const int nt = n > 8192 ? omp_get_max_threads() : 1;
#pragma omp parallel for num_threads(nt) schedule(static) if (nt > 1)
    for (std::size_t i = 0; i < n; ++i) {
      const double im = p_.invm[i];
      p_.vx[i] += hh * (g_.x + p_.ex[i] * im + p_.ax[i]);
      p_.vy[i] += hh * (g_.y + p_.ey[i] * im + p_.ay[i]);
      p_.vz[i] += hh * (g_.z + p_.ez[i] * im + p_.az[i]);
    }
  } else {
    for (const int32_t i : members_) {
      const double im = p_.invm[i];
      p_.vx[i] += hh * (g_.x + p_.ex[i] * im + p_.ax[i]);
      p_.vy[i] += hh * (g_.y + p_.ey[i] * im + p_.ay[i]);
      p_.vz[i] += hh * (g_.z + p_.ez[i] * im + p_.az[i]);
    }
  }
  for (const int32_t i : members_) {
    p_.wx[i] += hh * p_.bx[i]; p_.wy[i] += hh * p_.by[i]; p_.wz[i] += hh * p_.bz[i];
  }
}

template <LawKind L>
void System::compute_forces(int64_t step_index) {
  // Contact forces at the positions after the drift of step `step_index`, i.e. at
  // t = (step_index + 1) h. Serial over the (few) listed pairs of a dilute stream: the
  // accumulation order is fixed, so results do not depend on the thread count.
  const double h = h_;
  const double t = double(step_index + 1) * h_;
  const std::size_t nm = mats_.size();
  for (const int32_t i : members_) {
    p_.ax[i] = p_.ay[i] = p_.az[i] = 0.0;
    p_.bx[i] = p_.by[i] = p_.bz[i] = 0.0;
  }
  for (auto& e : pairs_) {
    const int32_t i = e.i, j = e.j;
    const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
    const double rs = p_.rad[i] + p_.rad[j];
    const double d2 = norm2(d);
    if (d2 >= rs * rs) {
      if (e.active) { e.active = false; e.s = Spring{}; }
      continue;
    }
    const double dist = std::sqrt(d2);
    const double delta = rs - dist;
    const Vec3 n = (1.0 / dist) * d;  // from i to j
    if (delta > max_overlap_ * std::min(p_.rad[i], p_.rad[j]))
      unstable(step_index + 1, p_.id[delta > 0 ? i : j],
               "overlap with particle " + std::to_string(p_.id[j]) + " is " +
                   std::to_string(delta / std::min(p_.rad[i], p_.rad[j])) +
                   " of the smaller radius (limit " + std::to_string(max_overlap_) + ")");
    const double ai = p_.rad[i] - 0.5 * delta, aj = p_.rad[j] - 0.5 * delta;  // lever arms [m]
    const Vec3 wi{p_.wx[i], p_.wy[i], p_.wz[i]}, wj{p_.wx[j], p_.wy[j], p_.wz[j]};
    const Vec3 dv{p_.vx[i] - p_.vx[j], p_.vy[i] - p_.vy[j], p_.vz[i] - p_.vz[j]};
    const Vec3 vrel = dv + cross(ai * wi + aj * wj, n);
    if (!e.active) {
      e.active = true;
      e.s = Spring{};
      const Vec3 xi{p_.px[i], p_.py[i], p_.pz[i]};
      collisions.push_back({t, xi + ai * n, dot(dv, n), p_.id[i], p_.id[j]});
      ++p_.ncoll[i];
      ++p_.ncoll[j];
      ++stats_.contacts_pp;
    }
    const double twist = 0.5 * h * dot(wi + wj, n);
    const ContactConst c = pair_const<L>(table_[p_.mat[i] * nm + p_.mat[j]], p_.rad[i], p_.rad[j],
                                         p_.mass[i], p_.mass[j], shear_ratio_);
    Vec3 ft;
    double fn;
    const Vec3 F = contact_force<L>(c, delta, n, vrel, twist, h, e.s, ft, fn);
    const double imi = p_.invm[i], imj = p_.invm[j];
    p_.ax[i] += F.x * imi; p_.ay[i] += F.y * imi; p_.az[i] += F.z * imi;
    p_.ax[j] -= F.x * imj; p_.ay[j] -= F.y * imj; p_.az[j] -= F.z * imj;
    const Vec3 tq = cross(n, ft);  // torque per unit lever arm, same sign on both bodies
    const double ci = ai * p_.invI[i], cj = aj * p_.invI[j];
    p_.bx[i] += ci * tq.x; p_.by[i] += ci * tq.y; p_.bz[i] += ci * tq.z;
    p_.bx[j] += cj * tq.x; p_.by[j] += cj * tq.y; p_.bz[j] += cj * tq.z;
  }
  for (auto& e : wpairs_) {
    const int32_t i = e.i;
    const Wall& W = walls_[e.w];
    const Vec3 xi{p_.px[i], p_.py[i], p_.pz[i]};
    Vec3 nw;
    double gm = 1.0;
    const double dist = W.distance(xi, &nw, &gm);
    const double delta = p_.rad[i] - dist;
    if (delta <= 0.0) {
      if (e.active) { e.active = false; e.s = Spring{}; }
      continue;
    }
    if (delta > max_overlap_ * p_.rad[i])
      unstable(step_index + 1, p_.id[i],
               "overlap with wall '" + W.name + "' is " + std::to_string(delta / p_.rad[i]) +
                   " of the radius (limit " + std::to_string(max_overlap_) + ")");
    const Vec3 n = -nw;  // from the particle towards the wall
    const double ai = p_.rad[i] - 0.5 * delta;
    const Vec3 wi{p_.wx[i], p_.wy[i], p_.wz[i]};
    const Vec3 v{p_.vx[i], p_.vy[i], p_.vz[i]};
    const Vec3 vrel = v + ai * cross(wi, n);
    if (!e.active) {
      e.active = true;
      e.s = Spring{};
      wall_events.push_back({t, xi + ai * n, dot(v, n), p_.id[i], e.w});
      ++p_.nwall[i];
      ++stats_.contacts_pw;
    }
    const double twist = 0.5 * h * dot(wi, n);
    const ContactConst c = wall_const<L>(table_[p_.mat[i] * nm + W.material], p_.rad[i], p_.mass[i],
                                         shear_ratio_);
    Vec3 ft;
    double fn;
    Vec3 F = contact_force<L>(c, delta, n, vrel, twist, h, e.s, ft, fn);
    // Conservative wall: the elastic normal force is -dU/dx with U(delta = r - sdf(x)), i.e.
    // f_n(delta) grad(sdf), whose length is f_n |grad sdf|; the trilinear gradient is not a
    // unit vector, and using the unit normal alone would make the force non-conservative
    // (energy pumped into a particle bouncing in a bore). Planes: |grad| = 1, unchanged.
    if (gm != 1.0) F -= ((gm - 1.0) * fn) * n;
    const double imi = p_.invm[i];
    p_.ax[i] += F.x * imi; p_.ay[i] += F.y * imi; p_.az[i] += F.z * imi;
    const Vec3 tq = cross(n, ft);
    const double ci = ai * p_.invI[i];
    p_.bx[i] += ci * tq.x; p_.by[i] += ci * tq.y; p_.bz[i] += ci * tq.z;
  }
}

namespace {
// The free-flight update over [i0, i1) (System::free_flight): a separate function with restrict
// pointers so that the compiler vectorises it (members masked by a select, not skipped).
void free_flight_update(std::size_t i0, std::size_t i1, double H, double gx, double gy, double gz,
                        const uint8_t* __restrict mem, const double* __restrict invm,
                        const double* __restrict ex, const double* __restrict ey,
                        const double* __restrict ez, double* __restrict px, double* __restrict py,
                        double* __restrict pz, double* __restrict vx, double* __restrict vy,
                        double* __restrict vz) {
#pragma omp simd
  for (std::size_t i = i0; i < i1; ++i) {
    const double im = invm[i];
    const double ax = gx + ex[i] * im, ay = gy + ey[i] * im, az = gz + ez[i] * im;
    const double f = mem[i] ? 0.0 : H;  // members: x += 0, v += 0 (bit-identical no-op)
    const double fh = 0.5 * f;
    px[i] += f * (vx[i] + fh * ax);
    py[i] += f * (vy[i] + fh * ay);
    pz[i] += f * (vz[i] + fh * az);
    vx[i] += f * ax;
    vy[i] += f * ay;
    vz[i] += f * az;
  }
}
}  // namespace

void System::free_flight(int64_t nsteps) {
  // One exact step over H for every particle outside the contact groups:
  // x += v H + a H^2/2, v += a H, a = g + F_ext/m constant over the interval.
  // Two passes per thread block: (1) the plane-crossing test from the old state (rare hits
  // recorded from the exact path, as before), (2) the update itself, branch-free over
  // structure-of-arrays with restrict pointers so that it vectorises (members are masked by a
  // select, not skipped). The contact accelerations a, b of a free particle are zero already:
  // a particle with an open contact is always a group member (its pair is linked, gap < 0),
  // and compute_forces zeroes a, b of every member before accumulating, so a particle leaving
  // the groups carries the zero of its last force evaluation without an open contact.
  const std::size_t n = p_.size();
  const double H = double(nsteps) * h_;
  const double t0 = time();
  const bool rec = !planes_.empty();
  const int32_t np = int32_t(planes_.size());
  const int nt = n > 8192 ? omp_get_max_threads() : 1;
  if (int(tbuf_.size()) < nt) tbuf_.resize(nt);
  const uint8_t* __restrict mem = is_member_.data();
  double* __restrict px = p_.px.data();
  double* __restrict py = p_.py.data();
  double* __restrict pz = p_.pz.data();
  double* __restrict vx = p_.vx.data();
  double* __restrict vy = p_.vy.data();
  double* __restrict vz = p_.vz.data();
  const double* __restrict ex = p_.ex.data();
  const double* __restrict ey = p_.ey.data();
  const double* __restrict ez = p_.ez.data();
  const double* __restrict invm = p_.invm.data();
  const double gx = g_.x, gy = g_.y, gz = g_.z, hH = 0.5 * H;
#pragma omp parallel num_threads(nt) if (nt > 1)
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    const std::size_t i0 = n * t / T, i1 = n * (t + 1) / T;
    if (rec) {
      auto& buf = tbuf_[t];
      for (std::size_t i = i0; i < i1; ++i) {
        if (mem[i]) continue;
        const double az = gz + ez[i] * invm[i];
        const double z1 = pz[i] + H * (vz[i] + hH * az);
        const int32_t s = p_.slot[i];
        if ((s < np && z1 >= planes_[s]) || (s > 0 && z1 < planes_[s - 1])) {
          const double im = invm[i];
          const Vec3 a0{gx + ex[i] * im, gy + ey[i] * im, az};
          const int32_t sn = slot_of(z1, false);
          record_crossings(buf, int32_t(i), s, sn, {px[i], py[i], pz[i]}, {vx[i], vy[i], vz[i]}, a0, t0, H);
          p_.slot[i] = sn;
        }
      }
    }
    free_flight_update(i0, i1, H, gx, gy, gz, mem, invm, ex, ey, ez, px, py, pz, vx, vy, vz);
  }
  merge_thread_crossings();
}

double System::time_free_flight(int64_t repeats) {
  // Benchmark hook: `repeats` calls of the free-flight kernel over one flight step on the
  // current particles (all free), timed; the particle state, slots and crossing buffer are
  // then restored bit for bit, so the system is unchanged. [s]
  const Particles saved = p_;
  const std::size_t ncross = crossings.size();
  std::vector<uint8_t> mem_saved = is_member_;
  is_member_.assign(p_.size(), 0);
  const auto c0 = std::chrono::steady_clock::now();
  for (int64_t k = 0; k < repeats; ++k) free_flight(nflight_);
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
  p_ = saved;
  crossings.resize(ncross);
  is_member_ = std::move(mem_saved);
  return dt;
}

// ---------------------------------------------------------------------------------------
// Multi-rate look-ahead
bool System::wall_reach(const Wall& W, Vec3 x0, Vec3 v, Vec3 a, double dev, double r,
                        double T) const {
  // Can a sphere of radius r whose path deviates from the free flight x0 + v t + a t^2/2 by at
  // most dev t come within r + margin of the wall W for some t in [0, T]?
  // Conservative advancement along the parabola: with L the Lipschitz constant of the wall
  // distance f, phi(t) = f(x_free(t)) - L dev t bounds f(x(t)) from below, and over [t, t + dt]
  // phi drops by at most L (|v + a t| + |a| (T - t) + dev) dt. So from a point where
  // phi - r - margin = g > 0 the path is clear for dt = g / (L (...)); and it is clear to T when
  // g exceeds L times the longest possible remaining path. Undecided after 64 evaluations
  // (a grazing path): reported as reachable, which is always safe. A plane: the same with
  // L = 1. Compared with the single test at t = 0 (gap < L ((|v| + D) T + |a| T^2/2)), this
  // sees that a particle just inserted in front of an outlet flies away from the body.
  const double L = W.lipschitz, am = norm(a);
  const double reach0 = L * ((norm(v) + dev) * T + 0.5 * am * T * T) + margin_;
  if (W.lower_bound(x0) - r >= reach0) return false;  // far from the wall: no evaluation
  double t = 0.0;
  for (int it = 0; it < 64; ++it) {
    const Vec3 x = x0 + t * v + (0.5 * t * t) * a;
    const double g = W.distance(x, nullptr) - L * dev * t - r - margin_;
    if (g <= 0.0) return true;
    const double vt = norm(v + t * a), rest = T - t;
    if (L * ((vt + dev) * rest + 0.5 * am * rest * rest) < g) return false;
    t += g / (L * (vt + am * rest + dev));
    if (t >= T) return false;
  }
  return true;
}

int64_t System::pending_cut(int64_t nsteps) {
  // The particles scheduled to enter during this interval (entry step s_e inside it) did not
  // take part in the look-ahead. A particle that provably touches nothing from s_e to the
  // interval end is left queued: it enters at the next interval start by its exact free
  // flight (the state a small-step run gives it to round-off, with the same events). If one
  // could touch a particle, another new particle or a wall, the interval is cut at the
  // earliest such entry step and the particle enters there (the look-ahead bounds hold for
  // any shorter interval, so the groups stay valid). Returned: the step where the interval
  // ends. Tests, with the real particles' look-ahead state at the interval start t0:
  //  * new particle p - particle j: p's path x_p(t) = x_e + v_e (t - t_e) + g (t - t_e)^2/2 is
  //    one parabola over the whole interval, so evaluated at t0 (before p exists: a virtual
  //    position behind the outlet) the same bound as between two particles applies:
  //    gap < |v_p - v_j| H + |g - a_j| H^2/2 + D_j H + margin;
  //  * p - q both new: the same with D = 0;
  //  * p - wall: wall_reach from the entry state at s_e over the rest of the interval.
  const int64_t end = step_ + nsteps;
  const double H = double(nsteps) * h_;
  const double t0 = time();
  struct Virt { Vec3 x, v; double r; int64_t wake; };
  std::vector<Virt> vs;
  int64_t cut = end;
  for (std::size_t k = pend_next_; k < pend_.size(); ++k) {
    const Pending& q = pend_[k];
    const int64_t wake = wake_step(q.t);
    if (wake >= end) break;  // sorted by time: the rest enter later
    const double tau = t0 - q.t;  // <= 0
    const Virt p{q.pos + tau * q.vel + (0.5 * tau * tau) * g_, q.vel + tau * g_, q.radius, wake};
    int64_t mine = end;
    // walls, from the entry state
    const double de = double(wake) * h_ - q.t;
    const Vec3 xe = q.pos + de * q.vel + (0.5 * de * de) * g_, ve = q.vel + de * g_;
    const double Te = double(end - wake) * h_;
    for (const Wall& W : walls_)
      if (!W.absorbing && wall_reach(W, xe, ve, g_, 0.0, q.radius, Te)) mine = wake;
    if (pp_contacts_) {
      // real particles near the path (the grid of the look-ahead)
      if (mine == end && la_grid_) {
        const double R = p.r + la_rmax_ + (norm(p.v - la_ub_) + la_vdev_ + la_dmax_) * H +
                         0.5 * (norm(g_ - la_ab_) + la_adev_) * H * H + margin_;
        sweep_.visit(p.x - Vec3{R, R, R}, p.x + Vec3{R, R, R}, [&](int32_t j) {
          if (mine < end) return;
          const Vec3 xj{p_.px[j], p_.py[j], p_.pz[j]}, vj{p_.vx[j], p_.vy[j], p_.vz[j]};
          const Vec3 aj{acc_[3 * j], acc_[3 * j + 1], acc_[3 * j + 2]};
          const double gap = norm(xj - p.x) - p.r - p_.rad[j];
          const double bound = norm(p.v - vj) * H + 0.5 * norm(g_ - aj) * H * H + dev_[j] * H + margin_;
          if (gap < bound) mine = wake;
        });
      }
      // the other new particles of the interval (earlier ones: the pair enters at the first)
      for (const Virt& o : vs) {
        const double gap = norm(o.x - p.x) - p.r - o.r;
        if (gap < norm(o.v - p.v) * H + margin_) mine = std::min(mine, o.wake);
      }
    }
    cut = std::min(cut, mine);
    vs.push_back(p);
  }
  return cut;
}

template <LawKind L>
bool System::build_groups(int64_t nsteps, std::size_t limit) {
  // Which particles can touch another particle or a wall within the interval H?
  //
  // Free flight of two particles: their separation changes by at most
  //   |v_i - v_j| H + |a_i - a_j| H^2/2            (exact relative trajectory bound)
  // A particle inside a contact group deviates from its free flight by at most D_i H, where
  // D_i bounds |v_i(t) - v_i(0) - a_i t|. D_i follows from energy: contacts are elastic or
  // dissipative, so in the centre-of-mass frame of the group (walls: the lab frame, walls
  // are fixed) no particle can be faster than sqrt(2 E / m_i), E = translational and
  // rotational kinetic energy plus the elastic energy stored in the open contacts of the
  // group, enlarged by the safety factor (1 + energy_safety_) for the O((omega h)^2) energy
  // error of velocity Verlet. A pair (i, j) is linked when
  //   gap_ij < |v_i - v_j| H + |a_i - a_j| H^2/2 + (D_i + D_j) H + margin,
  // a particle and a wall when its path can come within r_i + margin of the wall (tested by
// conservative advancement along the free-flight parabola, System::wall_reach).
  // Linked particles form components (union-find); D is recomputed for the components and
  // the search repeated until no link is added (D only grows, so this terminates). Pairs
  // never linked cannot touch within H: collisions are never missed.
  const std::size_t n = p_.size();
  const double H = double(nsteps) * h_;
  pairs_.clear();
  wpairs_.clear();
  members_.clear();
  is_member_.assign(n, 0);
  la_grid_ = false;
  la_dmax_ = 0.0;
  if (n == 0) return true;
  dev_.assign(n, 0.0);
  uf_.resize(n);
  std::vector<double>& ax = acc_;  // free-flight accelerations, 3 per particle
  ax.resize(3 * n);
  Vec3 ub, ab;
  double rmax = 0, rmin = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    const double im = p_.invm[i];
    ax[3 * i] = g_.x + p_.ex[i] * im;
    ax[3 * i + 1] = g_.y + p_.ey[i] * im;
    ax[3 * i + 2] = g_.z + p_.ez[i] * im;
    ub += Vec3{p_.vx[i], p_.vy[i], p_.vz[i]};
    ab += Vec3{ax[3 * i], ax[3 * i + 1], ax[3 * i + 2]};
    rmax = std::max(rmax, p_.rad[i]);
    rmin = std::min(rmin, p_.rad[i]);
  }
  ub *= 1.0 / double(n);
  ab *= 1.0 / double(n);
  auto vel = [&](std::size_t i) { return Vec3{p_.vx[i], p_.vy[i], p_.vz[i]}; };
  auto acc = [&](std::size_t i) { return Vec3{ax[3 * i], ax[3 * i + 1], ax[3 * i + 2]}; };
  auto pos = [&](std::size_t i) { return Vec3{p_.px[i], p_.py[i], p_.pz[i]}; };
  double vdev_max = 0, adev_max = 0;
  for (std::size_t i = 0; i < n; ++i) {
    vdev_max = std::max(vdev_max, norm(vel(i) - ub));
    adev_max = std::max(adev_max, norm(acc(i) - ab));
  }
  const double margin = 1e-3 * rmin;  // [m] covers round-off of positions (~1e-16 |x|)
  margin_ = margin;
  sweep_.build(p_.px.data(), p_.py.data(), p_.pz.data(), n);
  la_grid_ = true;
  la_ub_ = ub;
  la_ab_ = ab;
  la_vdev_ = vdev_max;
  la_adev_ = adev_max;
  la_rmax_ = rmax;

  auto linked = [&](std::size_t i, std::size_t j) {
    const double gap = norm(pos(j) - pos(i)) - p_.rad[i] - p_.rad[j];
    const double bound = norm(vel(i) - vel(j)) * H + 0.5 * norm(acc(i) - acc(j)) * H * H +
                         (dev_[i] + dev_[j]) * H + margin;
    return gap < bound;
  };
  std::vector<uint8_t> searched;  // only the components' members search again
  double dmax = 0.0;
  // a member's links: to non-members (D_j = 0) through the grid, within the reach of i's own
  // bound; member-member links apart (member_pairs), so that one large D does not widen the
  // grid query of every member
  auto search = [&](std::size_t i) {
    if (!pp_contacts_) return;
    const Vec3 xi = pos(i);
    const double R = p_.rad[i] + rmax + (norm(vel(i) - ub) + vdev_max + dev_[i]) * H +
                     0.5 * (norm(acc(i) - ab) + adev_max) * H * H + margin;
    sweep_.visit(xi - Vec3{R, R, R}, xi + Vec3{R, R, R}, [&](int32_t j) {
      if (is_member_[j]) return;
      if (linked(i, j)) pairs_.push_back({int32_t(std::min<std::size_t>(i, j)),
                                          int32_t(std::max<std::size_t>(i, j)), false, {}, 0});
    });
  };
  auto member_pairs = [&]() {
    if (!pp_contacts_) return;
    const std::size_t m = members_.size();
    if (m <= 512) {  // all pairs: cheaper than grid queries at the widest deviation
      for (std::size_t a = 0; a < m; ++a)
        for (std::size_t b = a + 1; b < m; ++b)
          if (linked(std::size_t(members_[a]), std::size_t(members_[b])))
            pairs_.push_back({members_[a], members_[b], false, {}, 0});  // members_ ascending
      return;
    }
    for (const int32_t i : members_) {
      const Vec3 xi = pos(i);
      const double R = p_.rad[i] + rmax + (norm(vel(i) - ub) + vdev_max + dev_[i] + dmax) * H +
                       0.5 * (norm(acc(i) - ab) + adev_max) * H * H + margin;
      sweep_.visit(xi - Vec3{R, R, R}, xi + Vec3{R, R, R}, [&](int32_t j) {
        if (!is_member_[j] || j <= i) return;
        if (linked(std::size_t(i), std::size_t(j))) pairs_.push_back({i, j, false, {}, 0});
      });
    }
  };
  auto wall_search = [&](std::size_t i) {
    for (std::size_t w = 0; w < walls_.size(); ++w) {
      const Wall& W = walls_[w];
      if (W.absorbing) continue;
      if (wall_reach(W, pos(i), vel(i), acc(i), dev_[i], p_.rad[i], H))
        wpairs_.push_back({int32_t(i), int32_t(w), false, {}, 0});
    }
  };
  // iteration 0: every pair closer than r_i + r_j + the largest free-flight bound, no
  // deviation (sort and sweep)
  if (pp_contacts_) {
    const double bmax = 2 * rmax + 2 * vdev_max * H + adev_max * H * H + margin;
    const double b2 = bmax * bmax;
    sweep_.for_each_pair(bmax, [&](int32_t i, int32_t j) {
      const double dx = p_.px[j] - p_.px[i], dy = p_.py[j] - p_.py[i], dz = p_.pz[j] - p_.pz[i];
      if (dx * dx + dy * dy + dz * dz >= b2) return;
      if (linked(std::size_t(i), std::size_t(j)))
        pairs_.push_back({std::min(i, j), std::max(i, j), false, {}, 0});
    });
  }
  for (std::size_t i = 0; i < n; ++i) wall_search(i);
  if (pairs_.empty() && wpairs_.empty()) return true;

  struct Comp {
    double M, ke, erot, stored, aext, krel;
    Vec3 P;
    bool wall;
  };
  std::vector<Comp> comp(n);
  auto find = [&](int32_t a) {
    while (uf_[a] != a) { uf_[a] = uf_[uf_[a]]; a = uf_[a]; }
    return a;
  };
  const std::size_t nm = mats_.size();
  // the link sets of the previous search, sorted: the iteration stops when a search with the
  // new deviation bounds reproduces them exactly (the pair links only grow with D; comparing
  // the sets, not their sizes, also covers the wall test, whose bounded-iteration answer is
  // conservative but not strictly monotone in D)
  auto by_ij = [](const PairEntry& a, const PairEntry& b) { return a.i != b.i ? a.i < b.i : a.j < b.j; };
  auto by_iw = [](const WallEntry& a, const WallEntry& b) { return a.i != b.i ? a.i < b.i : a.w < b.w; };
  std::sort(pairs_.begin(), pairs_.end(), by_ij);
  std::sort(wpairs_.begin(), wpairs_.end(), by_iw);
  std::vector<std::pair<int32_t, int32_t>> prev_pp, prev_pw;
  auto snapshot = [&]() {
    prev_pp.clear();
    prev_pw.clear();
    for (const auto& e : pairs_) prev_pp.push_back({e.i, e.j});
    for (const auto& e : wpairs_) prev_pw.push_back({e.i, e.w});
  };
  auto same = [&]() {
    if (pairs_.size() != prev_pp.size() || wpairs_.size() != prev_pw.size()) return false;
    for (std::size_t k = 0; k < pairs_.size(); ++k)
      if (pairs_[k].i != prev_pp[k].first || pairs_[k].j != prev_pp[k].second) return false;
    for (std::size_t k = 0; k < wpairs_.size(); ++k)
      if (wpairs_[k].i != prev_pw[k].first || wpairs_[k].w != prev_pw[k].second) return false;
    return true;
  };
  snapshot();
  for (int iter = 0; iter < 1000; ++iter) {
    ++stats_.group_iterations;
    // members and components
    for (const int32_t m : members_) is_member_[m] = 0;
    members_.clear();
    for (const auto& e : pairs_) { is_member_[e.i] = 1; is_member_[e.j] = 1; }
    for (const auto& e : wpairs_) is_member_[e.i] = 1;
    for (std::size_t i = 0; i < n; ++i)
      if (is_member_[i]) members_.push_back(int32_t(i));
    if (members_.size() > limit) {  // percolating: the caller retries with a shorter interval
      for (const int32_t m : members_) is_member_[m] = 0;
      members_.clear();
      pairs_.clear();
      wpairs_.clear();
      return false;
    }
    for (const int32_t m : members_) { uf_[m] = m; comp[m] = Comp{0, 0, 0, 0, 0, 0, {}, false}; }
    for (const auto& e : pairs_) {
      const int32_t a = find(e.i), b = find(e.j);
      if (a != b) uf_[std::max(a, b)] = std::min(a, b);
    }
    // energies of the components
    for (const int32_t m : members_) {
      Comp& c = comp[find(m)];
      const Vec3 v = vel(m), w{p_.wx[m], p_.wy[m], p_.wz[m]};
      c.M += p_.mass[m];
      c.P += p_.mass[m] * v;
      c.ke += 0.5 * p_.mass[m] * norm2(v);
      c.erot += 0.5 / p_.invI[m] * norm2(w);
      c.aext = std::max(c.aext, norm(Vec3{p_.ex[m], p_.ey[m], p_.ez[m]}) * p_.invm[m]);
    }
    for (const auto& e : pairs_) {
      auto it = pp_hist_.find(pp_key(p_.id[e.i], p_.id[e.j]));
      if (it != pp_hist_.end()) comp[find(e.i)].stored += stored_energy_pair<L>(e.i, e.j, it->second);
    }
    for (const auto& e : wpairs_) {
      Comp& c = comp[find(e.i)];
      c.wall = true;
      auto it = pw_hist_.find(pw_key(p_.id[e.i], e.w));
      if (it != pw_hist_.end()) c.stored += stored_energy_wall<L>(e.i, e.w, it->second);
    }
    for (const int32_t m : members_) {
      Comp& c = comp[find(m)];
      if (!c.wall) c.krel += 0.5 * p_.mass[m] * norm2(vel(m) - (1.0 / c.M) * c.P);
    }
    dmax = 0.0;
    const double gH = norm(g_) * H;
    for (const int32_t m : members_) {
      const Comp& c = comp[find(m)];
      double d;
      if (c.wall) {
        const double E = (c.ke + c.erot + c.stored) * (1.0 + energy_safety_);
        d = std::sqrt(2.0 * E / p_.mass[m]) + 2.0 * (c.aext + norm(g_)) * H + gH + norm(vel(m));
      } else {
        const Vec3 V = (1.0 / c.M) * c.P;
        const double E = (c.krel + c.erot + c.stored) * (1.0 + energy_safety_);
        d = std::sqrt(2.0 * E / p_.mass[m]) + 4.0 * c.aext * H + norm(vel(m) - V);
      }
      dev_[m] = std::max(dev_[m], d);
      dmax = std::max(dmax, dev_[m]);
    }
    (void)nm;
    // search again from the members with their deviation bounds
    pairs_.clear();
    wpairs_.clear();
    for (const int32_t m : members_) {
      search(std::size_t(m));
      wall_search(std::size_t(m));
    }
    member_pairs();
    std::sort(pairs_.begin(), pairs_.end(), by_ij);
    std::sort(wpairs_.begin(), wpairs_.end(), by_iw);
    if (same()) break;
    snapshot();
  }
  la_dmax_ = dmax;
  // final member list (the last search can only have reproduced the same sets)
  for (const int32_t m : members_) is_member_[m] = 0;
  members_.clear();
  std::sort(pairs_.begin(), pairs_.end(),
            [](const PairEntry& a, const PairEntry& b) { return a.i != b.i ? a.i < b.i : a.j < b.j; });
  refresh_members();
  load_history();
  return true;
}

// ---------------------------------------------------------------------------------------
// Stepping
template <LawKind L>
void System::interval_global(int64_t n) {
  if (!lists_valid_) rebuild_verlet();
  else load_history();
  for (int64_t s = 0; s < n; ++s) {
    const int64_t idx = step_ + s;
    kick_drift_all(idx);
    const double hh = 0.5 * h_;
    for (const int32_t i : members_) {
      p_.wx[i] += hh * p_.bx[i]; p_.wy[i] += hh * p_.by[i]; p_.wz[i] += hh * p_.bz[i];
    }
    if (2.0 * disp_ > skin_) {
      store_history();
      rebuild_verlet();
    }
    compute_forces<L>(idx);
    kick_members_and_all(true);
  }
  store_history();
  stats_.small_updates += n * int64_t(p_.size());
}

int64_t System::safe_jump(int64_t remaining) const {
  // While no contact of the groups is open, every member is in exact free flight, so a pair
  // can touch no earlier than tau = (gap - margin) / (|v_i - v_j| + |a_i - a_j| T/2) (the
  // relative trajectory is a parabola; T = the rest of the interval bounds t), a member and a
  // wall no earlier than (gap - margin) / (L_w (|v_i| + |a_i| T/2)). Returns the number of
  // whole contact steps that can be jumped by exact free flight (0: step normally); one step
  // is kept in hand so that a contact starts in a small step exactly as in the global run.
  for (const auto& e : pairs_)
    if (e.active) return 0;
  for (const auto& e : wpairs_)
    if (e.active) return 0;
  const double T = double(remaining) * h_;
  double tau = std::numeric_limits<double>::infinity();
  auto acc = [&](int32_t i) {
    const double im = p_.invm[i];
    return Vec3{g_.x + p_.ex[i] * im, g_.y + p_.ey[i] * im, g_.z + p_.ez[i] * im};
  };
  for (const auto& e : pairs_) {
    const int32_t i = e.i, j = e.j;
    const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
    const double gap = norm(d) - p_.rad[i] - p_.rad[j] - margin_;
    if (gap <= 0) return 0;
    const Vec3 dv{p_.vx[j] - p_.vx[i], p_.vy[j] - p_.vy[i], p_.vz[j] - p_.vz[i]};
    const double rate = norm(dv) + 0.5 * norm(acc(j) - acc(i)) * T;
    if (rate > 0) tau = std::min(tau, gap / rate);
  }
  for (const auto& e : wpairs_) {
    const int32_t i = e.i;
    const Wall& W = walls_[e.w];
    const double gap = W.distance({p_.px[i], p_.py[i], p_.pz[i]}, nullptr) - p_.rad[i] - margin_;
    if (gap <= 0) return 0;
    const double rate = W.lipschitz * (norm(Vec3{p_.vx[i], p_.vy[i], p_.vz[i]}) + 0.5 * norm(acc(i)) * T);
    if (rate > 0) tau = std::min(tau, gap / rate);
  }
  if (!(tau < T)) return remaining;
  const int64_t k = int64_t(std::floor(tau / h_)) - 1;
  return std::max<int64_t>(0, std::min(k, remaining));
}

void System::free_flight_members(int64_t k, int64_t step_index) {
  // the exact free flight of free_flight(), for the group members over k contact steps
  const double T = double(k) * h_;
  const double t0 = double(step_index) * h_;
  const int32_t np = int32_t(planes_.size());
  for (const int32_t i : members_) {
    const double im = p_.invm[i];
    const Vec3 a{g_.x + p_.ex[i] * im, g_.y + p_.ey[i] * im, g_.z + p_.ez[i] * im};
    const Vec3 v0{p_.vx[i], p_.vy[i], p_.vz[i]};
    const Vec3 x0{p_.px[i], p_.py[i], p_.pz[i]};
    const Vec3 x1{x0.x + T * (v0.x + 0.5 * T * a.x), x0.y + T * (v0.y + 0.5 * T * a.y),
                  x0.z + T * (v0.z + 0.5 * T * a.z)};
    p_.px[i] = x1.x; p_.py[i] = x1.y; p_.pz[i] = x1.z;
    p_.vx[i] = v0.x + T * a.x; p_.vy[i] = v0.y + T * a.y; p_.vz[i] = v0.z + T * a.z;
    if (np) {
      const int32_t s = p_.slot[i];
      if ((s < np && x1.z >= planes_[s]) || (s > 0 && x1.z < planes_[s - 1])) {
        const int32_t sn = slot_of(x1.z, false);
        record_crossings(crossings, i, s, sn, x0, v0, a, t0, T);
        p_.slot[i] = sn;
      }
    }
  }
}

template <LawKind L>
int64_t System::interval_multirate(int64_t n) {
  // The deviation bound of a group grows with its energy (a group touching a wall: its whole
  // lab-frame kinetic energy), and so does its reach: in a dense part of the stream over a long
  // interval the groups can percolate through the whole stream, each fixed-point iteration
  // costing O(members^2). Any shorter interval is as valid (the cut does not change the
  // physics: both modes stay equal), so the interval is quartered until the groups stay below
  // 24 + n/32 members; at 16 steps or fewer the groups are accepted whatever their size. The
  // length that worked is kept for the next interval and doubled after each interval that
  // needed no cut, back up to the flight step (la_len_, part of the checkpointed state): a
  // dense stream settles at its own effective flight step without paying an aborted
  // look-ahead per interval.
  const std::size_t limit = 24 + p_.size() / 32;
  if (la_len_ < 1) la_len_ = nflight_;
  n = std::min(n, la_len_);
  bool cut_here = false;
  while (!build_groups<L>(n, n > 16 ? limit : std::numeric_limits<std::size_t>::max())) {
    n = std::max<int64_t>(1, n / 4);
    ++stats_.shortened;
    cut_here = true;
  }
  la_len_ = cut_here ? n : std::min(nflight_, 2 * la_len_);
  const int64_t cut = pending_cut(n);
  if (cut < step_ + n) {
    n = cut - step_;
    ++stats_.insertion_cuts;
  }
  int64_t small = 0;
  for (int64_t s = 0; s < n && !members_.empty();) {
    const int64_t k = safe_jump(n - s);
    if (k >= 2) {  // contact-free stretch of the groups: one exact free-flight step
      free_flight_members(k, step_ + s);
      s += k;
      continue;
    }
    const int64_t idx = step_ + s;
    kick_drift_members(idx);
    compute_forces<L>(idx);
    kick_members_and_all(false);
    ++s;
    ++small;
  }
  store_history();
  free_flight(n);
  lists_valid_ = false;  // the pair lists now hold the groups, not a Verlet list
  stats_.small_updates += small * int64_t(members_.size());
  stats_.free_updates += int64_t(p_.size() - members_.size());
  stats_.group_members += int64_t(members_.size());
  return n;
}

template <LawKind L>
void System::advance_impl(int64_t nsteps, bool multirate) {
  update_pair_tables();
  int64_t left = nsteps;
  while (left > 0) {
    // intervals are aligned to multiples of nflight steps, so the cut does not depend on how
    // the caller splits an advance
    const int64_t into = step_ % nflight_;
    int64_t n = std::min(left, nflight_ - into);
    insert_pending();
    if (multirate) {
      n = interval_multirate<L>(n);
    } else {
      // the global run cuts its interval at the next entry step (insertion exact to h)
      const int64_t w = next_wake();
      if (w > step_ && w - step_ < n) n = w - step_;
      interval_global<L>(n);
    }
    step_ += n;
    left -= n;
    ++stats_.intervals;
    stats_.steps += n;
    // at a step boundary, first the particles entering at or before it (in the multi-rate
    // run also those placed here by their free flight, pending_cut), then the removal - at
    // the aligned boundaries and at the end of the advance only: the same steps and the same
    // particle order in both modes, whatever cuts the insertions make
    insert_pending();
    check_finite();
    if (step_ % nflight_ == 0 || left == 0) remove_escaped();
  }
}

void System::advance_steps(int64_t nsteps, bool multirate) {
  if (!(h_ > 0)) throw std::invalid_argument("set_stepping must be called before advance");
  if (law_ == LawKind::Linear) advance_impl<LawKind::Linear>(nsteps, multirate);
  else advance_impl<LawKind::HertzMindlin>(nsteps, multirate);
}

// ---------------------------------------------------------------------------------------
// Checkpoint state
//
// What determines the future of a system besides its set-up:
//  * the particle arrays, including the contact accelerations a, b of the last force
//    evaluation (the first half-kick of the next step uses them) and the plane slots;
//  * the contact history (tangential springs by id pair; a pair in the history is an open
//    contact: it is not counted again as a new event after the restore);
//  * the insertion queue, the step counter, the next id, the counters and stats;
//  * the undrained event buffers (collisions, wall events, crossings, removals);
//  * global mode only: the Verlet list (pairs by index), its validity and the accumulated
//    displacement, so that rebuilds happen at the same steps as in the uninterrupted run.
//    The multi-rate look-ahead is rebuilt at every interval start from the above alone (the
//    cell-list order is a sort of unique (cell, index) keys: independent of its history).
StateArrays System::export_state() const {
  StateArrays s;
  const Particles& p = p_;
  auto& f = s.f64;
  f["px"] = p.px; f["py"] = p.py; f["pz"] = p.pz;
  f["vx"] = p.vx; f["vy"] = p.vy; f["vz"] = p.vz;
  f["wx"] = p.wx; f["wy"] = p.wy; f["wz"] = p.wz;
  f["ax"] = p.ax; f["ay"] = p.ay; f["az"] = p.az;
  f["bx"] = p.bx; f["by"] = p.by; f["bz"] = p.bz;
  f["ex"] = p.ex; f["ey"] = p.ey; f["ez"] = p.ez;
  f["radius"] = p.rad; f["mass"] = p.mass; f["invm"] = p.invm; f["invI"] = p.invI;
  s.i32["material"] = p.mat; s.i32["ncoll"] = p.ncoll; s.i32["nwall"] = p.nwall;
  s.i32["slot"] = p.slot;
  s.i64["id"] = p.id;
  // contact history, sorted by key (a deterministic file)
  auto hist = [&](const std::unordered_map<uint64_t, Spring>& m, const std::string& name) {
    std::vector<std::pair<uint64_t, Spring>> v(m.begin(), m.end());
    std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<int64_t> k(v.size());
    std::vector<double> sf(3 * v.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
      k[i] = int64_t(v[i].first);
      sf[3 * i] = v[i].second.f.x; sf[3 * i + 1] = v[i].second.f.y; sf[3 * i + 2] = v[i].second.f.z;
    }
    s.i64[name + "_key"] = std::move(k);
    f[name + "_spring"] = std::move(sf);
  };
  hist(pp_hist_, "hist_pp");
  hist(pw_hist_, "hist_pw");
  // insertion queue (the unconsumed part)
  {
    std::vector<double> t, pos, vel, r;
    std::vector<int32_t> m;
    for (std::size_t k = pend_next_; k < pend_.size(); ++k) {
      const Pending& q = pend_[k];
      t.push_back(q.t);
      pos.insert(pos.end(), {q.pos.x, q.pos.y, q.pos.z});
      vel.insert(vel.end(), {q.vel.x, q.vel.y, q.vel.z});
      r.push_back(q.radius);
      m.push_back(q.material);
    }
    f["pending_time"] = std::move(t); f["pending_position"] = std::move(pos);
    f["pending_velocity"] = std::move(vel); f["pending_radius"] = std::move(r);
    s.i32["pending_material"] = std::move(m);
  }
  // counters, stepping parameters (checked/applied on import), set-up sizes (checked)
  s.i64["counters"] = {step_, next_id_, injected_, nflight_, int64_t(pp_contacts_),
                       int64_t(walls_.size()), int64_t(mats_.size()), int64_t(planes_.size()),
                       int64_t(lists_valid_), la_len_};
  f["parameters"] = {h_, skin_, max_overlap_, energy_safety_, disp_};
  s.i64["removed_per_boundary"] = removed_by_;
  const Stats& st = stats_;
  s.i64["stats"] = {st.steps, st.intervals, st.small_updates, st.free_updates, st.rebuilds,
                    st.group_iterations, st.inserted, st.removed, st.contacts_pp,
                    st.contacts_pw, st.insertion_wall_fixes, st.insertion_particle_fixes,
                    st.insertion_cuts, st.group_members, st.shortened};
  f["planes"] = planes_;
  // Verlet list of the global mode (valid only between global intervals)
  {
    std::vector<int32_t> pp, pw;
    if (lists_valid_) {
      for (const auto& e : pairs_) { pp.push_back(e.i); pp.push_back(e.j); }
      for (const auto& e : wpairs_) { pw.push_back(e.i); pw.push_back(e.w); }
    }
    s.i32["verlet_pairs"] = std::move(pp);
    s.i32["verlet_wall_pairs"] = std::move(pw);
  }
  // undrained event buffers
  {
    std::vector<double> t, pos, vn;
    std::vector<int64_t> ids;
    for (const auto& e : collisions) {
      t.push_back(e.t); pos.insert(pos.end(), {e.pos.x, e.pos.y, e.pos.z}); vn.push_back(e.vn);
      ids.push_back(e.id1); ids.push_back(e.id2);
    }
    f["ev_pp_time"] = std::move(t); f["ev_pp_position"] = std::move(pos);
    f["ev_pp_vn"] = std::move(vn); s.i64["ev_pp_ids"] = std::move(ids);
  }
  {
    std::vector<double> t, pos, vn;
    std::vector<int64_t> ids;
    std::vector<int32_t> w;
    for (const auto& e : wall_events) {
      t.push_back(e.t); pos.insert(pos.end(), {e.pos.x, e.pos.y, e.pos.z}); vn.push_back(e.vn);
      ids.push_back(e.id); w.push_back(e.wall);
    }
    f["ev_pw_time"] = std::move(t); f["ev_pw_position"] = std::move(pos);
    f["ev_pw_vn"] = std::move(vn); s.i64["ev_pw_id"] = std::move(ids); s.i32["ev_pw_wall"] = std::move(w);
  }
  // Plane crossings and removals are records of the same shape (time, position and velocity,
  // radius, id, an integer tag: plane or boundary, collision count): one writer for both.
  auto trajectory_records = [&](const auto& events, const std::string& pre, const std::string& tag,
                                auto tag_of) {
    std::vector<double> t, pv, r;
    std::vector<int64_t> ids;
    std::vector<int32_t> tg, nc;
    for (const auto& e : events) {
      t.push_back(e.t); r.push_back(e.radius); ids.push_back(e.id); tg.push_back(tag_of(e));
      nc.push_back(e.ncoll);
      pv.insert(pv.end(), {e.pos.x, e.pos.y, e.pos.z, e.vel.x, e.vel.y, e.vel.z});
    }
    f[pre + "_time"] = std::move(t); f[pre + "_posvel"] = std::move(pv);
    f[pre + "_radius"] = std::move(r); s.i64[pre + "_id"] = std::move(ids);
    s.i32[pre + "_" + tag] = std::move(tg); s.i32[pre + "_ncoll"] = std::move(nc);
  };
  trajectory_records(crossings, "ev_cross", "plane", [](const auto& e) { return e.plane; });
  trajectory_records(removals, "ev_rm", "boundary", [](const auto& e) { return e.boundary; });
  return s;
}

void System::import_state(const StateArrays& s) {
  auto need = [](const auto& m, const std::string& k) -> const auto& {
    auto it = m.find(k);
    if (it == m.end()) throw std::invalid_argument("state: missing array '" + k + "'");
    return it->second;
  };
  auto fv = [&](const std::string& k) -> const std::vector<double>& { return need(s.f64, k); };
  auto lv = [&](const std::string& k) -> const std::vector<int64_t>& { return need(s.i64, k); };
  auto iv = [&](const std::string& k) -> const std::vector<int32_t>& { return need(s.i32, k); };
  auto sized = [](const auto& v, std::size_t n, const std::string& k) -> const auto& {
    if (v.size() != n)
      throw std::invalid_argument("state: array '" + k + "' has " + std::to_string(v.size()) +
                                  " values, expected " + std::to_string(n));
    return v;
  };
  // 10 counters (9 in checkpoints written before the adaptive look-ahead length)
  std::vector<int64_t> cnt(lv("counters"));
  if (cnt.size() == 9) cnt.push_back(0);
  sized(cnt, 10, "counters");
  if (cnt[5] != int64_t(walls_.size()) || cnt[6] != int64_t(mats_.size()) ||
      cnt[7] != int64_t(planes_.size()))
    throw std::invalid_argument(
        "state: written by a system with " + std::to_string(cnt[5]) + " walls, " +
        std::to_string(cnt[6]) + " materials, " + std::to_string(cnt[7]) +
        " planes; this one has " + std::to_string(walls_.size()) + ", " +
        std::to_string(mats_.size()) + ", " + std::to_string(planes_.size()));
  if (fv("planes") != planes_) throw std::invalid_argument("state: the recording planes differ");
  if (cnt[4] != int64_t(pp_contacts_))
    throw std::invalid_argument("state: particle_contacts differs from this system's");
  const auto& par = sized(fv("parameters"), 5, "parameters");
  if (par[0] != h_ || cnt[3] != nflight_ || par[1] != skin_ || par[2] != max_overlap_)
    throw std::invalid_argument("state: stepping (h, nflight, skin, max_overlap) differs; call "
                                "set_stepping with the saved values first");
  const std::size_t n = lv("id").size();
  Particles p;
  auto d = [&](std::vector<double>& dst, const char* k) { dst = sized(fv(k), n, k); };
  d(p.px, "px"); d(p.py, "py"); d(p.pz, "pz");
  d(p.vx, "vx"); d(p.vy, "vy"); d(p.vz, "vz");
  d(p.wx, "wx"); d(p.wy, "wy"); d(p.wz, "wz");
  d(p.ax, "ax"); d(p.ay, "ay"); d(p.az, "az");
  d(p.bx, "bx"); d(p.by, "by"); d(p.bz, "bz");
  d(p.ex, "ex"); d(p.ey, "ey"); d(p.ez, "ez");
  d(p.rad, "radius"); d(p.mass, "mass"); d(p.invm, "invm"); d(p.invI, "invI");
  auto i = [&](std::vector<int32_t>& dst, const char* k) { dst = sized(iv(k), n, k); };
  i(p.mat, "material"); i(p.ncoll, "ncoll"); i(p.nwall, "nwall"); i(p.slot, "slot");
  p.id = lv("id");
  for (const int32_t m : p.mat)
    if (m < 0 || std::size_t(m) >= mats_.size() || mats_[m].rigid())
      throw std::invalid_argument("state: invalid particle material index");
  std::unordered_map<uint64_t, Spring> hp, hw;
  auto hist = [&](std::unordered_map<uint64_t, Spring>& m, const std::string& name) {
    const auto& k = lv(name + "_key");
    const auto& sf = sized(fv(name + "_spring"), 3 * k.size(), name + "_spring");
    for (std::size_t a = 0; a < k.size(); ++a)
      m.emplace(uint64_t(k[a]), Spring{{sf[3 * a], sf[3 * a + 1], sf[3 * a + 2]}});
  };
  hist(hp, "hist_pp");
  hist(hw, "hist_pw");
  std::vector<Pending> pend;
  {
    const auto& t = fv("pending_time");
    const std::size_t m = t.size();
    const auto& pos = sized(fv("pending_position"), 3 * m, "pending_position");
    const auto& vel = sized(fv("pending_velocity"), 3 * m, "pending_velocity");
    const auto& r = sized(fv("pending_radius"), m, "pending_radius");
    const auto& mt = sized(iv("pending_material"), m, "pending_material");
    for (std::size_t k = 0; k < m; ++k)
      pend.push_back({t[k], {pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]},
                      {vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]}, r[k], mt[k]});
  }
  const auto& rb = sized(lv("removed_per_boundary"), 6 + walls_.size(), "removed_per_boundary");
  // 15 counters (11 in checkpoints written before the insertion counters were added)
  const auto& st0 = lv("stats");
  std::vector<int64_t> st(st0);
  if (st.size() == 11) st.resize(15, 0);
  sized(st, 15, "stats");
  const auto& vp = iv("verlet_pairs");
  const auto& vw = iv("verlet_wall_pairs");
  if (vp.size() % 2 || vw.size() % 2) throw std::invalid_argument("state: odd Verlet pair arrays");
  for (const int32_t k : vp)
    if (k < 0 || std::size_t(k) >= n) throw std::invalid_argument("state: Verlet pair index out of range");
  for (std::size_t k = 0; k < vw.size(); k += 2)
    if (vw[k] < 0 || std::size_t(vw[k]) >= n || vw[k + 1] < 0 || std::size_t(vw[k + 1]) >= walls_.size())
      throw std::invalid_argument("state: Verlet wall pair out of range");
  // events
  std::vector<CollisionEvent> ev_pp;
  {
    const auto& t = fv("ev_pp_time");
    const std::size_t m = t.size();
    const auto& pos = sized(fv("ev_pp_position"), 3 * m, "ev_pp_position");
    const auto& vn = sized(fv("ev_pp_vn"), m, "ev_pp_vn");
    const auto& ids = sized(lv("ev_pp_ids"), 2 * m, "ev_pp_ids");
    for (std::size_t k = 0; k < m; ++k)
      ev_pp.push_back({t[k], {pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]}, vn[k], ids[2 * k], ids[2 * k + 1]});
  }
  std::vector<WallEvent> ev_pw;
  {
    const auto& t = fv("ev_pw_time");
    const std::size_t m = t.size();
    const auto& pos = sized(fv("ev_pw_position"), 3 * m, "ev_pw_position");
    const auto& vn = sized(fv("ev_pw_vn"), m, "ev_pw_vn");
    const auto& ids = sized(lv("ev_pw_id"), m, "ev_pw_id");
    const auto& w = sized(iv("ev_pw_wall"), m, "ev_pw_wall");
    for (std::size_t k = 0; k < m; ++k)
      ev_pw.push_back({t[k], {pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]}, vn[k], ids[k], w[k]});
  }
  std::vector<Crossing> ev_c;
  {
    const auto& t = fv("ev_cross_time");
    const std::size_t m = t.size();
    const auto& pv = sized(fv("ev_cross_posvel"), 6 * m, "ev_cross_posvel");
    const auto& r = sized(fv("ev_cross_radius"), m, "ev_cross_radius");
    const auto& ids = sized(lv("ev_cross_id"), m, "ev_cross_id");
    const auto& pl = sized(iv("ev_cross_plane"), m, "ev_cross_plane");
    const auto& nc = sized(iv("ev_cross_ncoll"), m, "ev_cross_ncoll");
    for (std::size_t k = 0; k < m; ++k) {
      Crossing c;
      c.plane = pl[k]; c.t = t[k];
      c.pos = {pv[6 * k], pv[6 * k + 1], pv[6 * k + 2]};
      c.vel = {pv[6 * k + 3], pv[6 * k + 4], pv[6 * k + 5]};
      c.radius = r[k]; c.ncoll = nc[k]; c.id = ids[k];
      ev_c.push_back(c);
    }
  }
  std::vector<Removal> ev_r;
  {
    const auto& t = fv("ev_rm_time");
    const std::size_t m = t.size();
    const auto& pv = sized(fv("ev_rm_posvel"), 6 * m, "ev_rm_posvel");
    const auto& r = sized(fv("ev_rm_radius"), m, "ev_rm_radius");
    const auto& ids = sized(lv("ev_rm_id"), m, "ev_rm_id");
    const auto& b = sized(iv("ev_rm_boundary"), m, "ev_rm_boundary");
    const auto& nc = sized(iv("ev_rm_ncoll"), m, "ev_rm_ncoll");
    for (std::size_t k = 0; k < m; ++k)
      ev_r.push_back({t[k], b[k], ids[k], {pv[6 * k], pv[6 * k + 1], pv[6 * k + 2]},
                      {pv[6 * k + 3], pv[6 * k + 4], pv[6 * k + 5]}, r[k], nc[k]});
  }
  // everything validated: commit
  p_ = std::move(p);
  pp_hist_ = std::move(hp);
  pw_hist_ = std::move(hw);
  pend_ = std::move(pend);
  pend_next_ = 0;
  step_ = cnt[0];
  next_id_ = cnt[1];
  injected_ = cnt[2];
  energy_safety_ = par[3];
  removed_by_ = rb;
  stats_ = Stats{st[0], st[1], st[2], st[3], st[4], st[5], st[6],
                 st[7], st[8], st[9], st[10], st[11], st[12], st[13], st[14]};
  collisions = std::move(ev_pp);
  wall_events = std::move(ev_pw);
  crossings = std::move(ev_c);
  removals = std::move(ev_r);
  for (auto& b : tbuf_) b.clear();
  pairs_.clear();
  wpairs_.clear();
  for (std::size_t k = 0; k < vp.size(); k += 2) pairs_.push_back({vp[k], vp[k + 1], false, {}, 0});
  for (std::size_t k = 0; k < vw.size(); k += 2) wpairs_.push_back({vw[k], vw[k + 1], false, {}, 0});
  refresh_members();
  lists_valid_ = cnt[8] != 0;
  la_len_ = cnt[9];
  disp_ = par[4];
}

}  // namespace powderstream::dem
