// SPDX-License-Identifier: GPL-3.0-or-later
// The multi-rate scheduler: one interval of the groups at the contact step (with exact
// free-flight jumps over their contact-free stretches) and the exact free flight of all others.
#include "dem/plane_crossings.hpp"
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace powderstream::dem {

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
    // members: x += 0, v += 0 (bit-identical no-op); a product, not a select, so that it
    // vectorises without mask registers
    const double f = H * double(mem[i] ^ 1);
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

int64_t System::safe_jump(int64_t remaining) const {
  // While no contact of the groups is open, every member is in exact free flight, so a pair
  // can touch no earlier than tau = (gap - margin) / (|v_i - v_j| + |a_i - a_j| T/2) (the
  // relative trajectory is a parabola; T = the rest of the interval bounds t), a member and a
  // wall no earlier than (gap - margin) / (L_w (|v_i| + |a_i| T/2)). Returns the number of
  // whole contact steps that can be jumped by exact free flight (0: step normally); one step
  // is kept in hand so that a contact starts in a small step exactly as in the global run.
  for (const uint8_t o : pair_open_)
    if (o) return 0;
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
  free_flight(n);
  lists_valid_ = false;  // the pair lists now hold the groups, not a Verlet list
  stats_.small_updates += small * int64_t(members_.size());
  stats_.free_updates += int64_t(p_.size() - members_.size());
  stats_.group_members += int64_t(members_.size());
  return n;
}

#define POWDERSTREAM_INSTANTIATE(e, name, id) \
  template int64_t System::interval_multirate<LawKind::e>(int64_t);
POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_INSTANTIATE)
#undef POWDERSTREAM_INSTANTIATE

}  // namespace powderstream::dem
