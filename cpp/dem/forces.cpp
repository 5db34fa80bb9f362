// SPDX-License-Identifier: GPL-3.0-or-later
// The contact force pass over the listed pairs and the elastic energy stored in the open
// contacts, for each compiled contact law.
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <limits>
#include <string>

namespace powderstream::dem {


void System::forces_prepare(int nt) {
  // what the pass on nt threads reads and writes besides the system: the thread events, the
  // incidence of the records, the split into blocks and the record arrays
  if (int(tev_.size()) < nt) tev_.resize(nt);
  if (nt == 1) return;
  if (!inc_valid_) build_incidence();
  if (split_threads_ != nt || icut_.back() != int32_t(p_.size())) split_pass(nt);
  const std::size_t np = pairs_.size(), nw = wpairs_.size();
  if (half_.size() < 2 * np + nw) half_.resize(2 * np + nw);
}

template <LawKind L>
void System::compute_forces(int64_t step_index, const TeamPass* team) {
  // Contact forces at the positions after the drift of step `step_index`, i.e. at
  // t = (step_index + 1) h. Each listed contact updates its spring and gives what it adds to
  // each of its bodies (a Half per side). On one thread they are added at once, in list order
  // (pairs, then walls). On several threads the pairs are split into blocks of whole runs of
  // one first particle, which own the particles of those runs (split_pass; in the global
  // mode's cell order a block is a slab of space): (1) each block adds its contacts at once to
  // its own particles, in list order, and writes a record (a Half, see system.hpp) for a
  // particle that also gets contacts from another block (shared: those near the slab's
  // faces); (2) each shared particle sums its records in the order of the one-thread pass. The
  // sum order is fixed by the lists alone, so every thread count gives the same bits - with
  // the project's -ffp-contract=off; a contracting build may fuse the one-thread pass's
  // product and sum (a multiply-add) and differ by round-off. In stage (2) a thread sums the
  // shared particles among its particles of the team steps (split_pass): once it is done,
  // every sum of those is written, by itself or before the barrier between the stages.
  // New-contact events and the counters are appended afterwards in list order (forces_finish).
  // With `team`, every thread of a running team calls this (interval_global's team steps,
  // after forces_prepare): each runs its block and its stage (2), with the team's barrier
  // between; the caller finishes the pass, and a thread may go on with its particles at once.
  const double h = h_;
  const double t = double(step_index + 1) * h_;
  const std::size_t nm = mats_.size();
  const std::size_t np = pairs_.size(), nw = wpairs_.size();
  const int nt = team ? team->threads : force_threads();
  if (!team) forces_prepare(nt);
  int64_t bad_pp = kNone, bad_pw = kNone;  // first pair / wall entry over the overlap limit
  enum : int { kOpen = 0, kApart = 1, kBad = 2 };

  // The pairs are evaluated in batches of kBatch list entries, in three passes: (a) which
  // entries touch, and the inputs of those that do, gathered; (b) the contact of each touching
  // one, vectorised over them (the contact law is written with selects, contact_laws.hpp);
  // (c) in list order, the entry's state, a new contact's event and what it adds to its two
  // bodies (pair_range). Lane-wise IEEE arithmetic, so the values are those of a scalar pass
  // bit for bit on every path (benchmarks/dem/results/contact_bed_avx512.md).
  const PairEntry* pe = pairs_.data();  // (not restrict: pass (c) writes the entries)
  uint8_t* popen = pair_open_.data();
  const double* __restrict px = p_.px.data();
  const double* __restrict py = p_.py.data();
  const double* __restrict pz = p_.pz.data();
  const double* __restrict vx = p_.vx.data();
  const double* __restrict vy = p_.vy.data();
  const double* __restrict vz = p_.vz.data();
  const double* __restrict wx = p_.wx.data();
  const double* __restrict wy = p_.wy.data();
  const double* __restrict wz = p_.wz.data();
  const double* __restrict rad = p_.rad.data();
  const double* __restrict mass = p_.mass.data();
  const double* __restrict invm = p_.invm.data();
  const double* __restrict invI = p_.invI.data();
  const int32_t* __restrict mat = p_.mat.data();
  const PairTable* __restrict table = table_.data();
  const double max_overlap = max_overlap_, shear_ratio = shear_ratio_;
  const int32_t nm_i = int32_t(nm);
  // the geometry of pair (i, j): overlap, unit normal from i to j, lever arms [m] and the
  // velocity difference (the batch and the new-contact event compute the same numbers)
  struct Geometry {
    double delta;
    Vec3 n;
    double ai, aj;
    Vec3 dv;
  };
  // (d: the centre distance from i to j [m], which the batch's pass (a) has computed)
  auto geometry_of = [&](const Vec3& d, int32_t i, int32_t j) __attribute__((always_inline)) {
    // (one aggregate, as pair_const: kept in registers in the vectorised pass)
    const double rs = rad[i] + rad[j];
    const double d2 = norm2(d);
    const double dist = std::sqrt(d2);
    const double delta = rs - dist;
    return Geometry{delta, (1.0 / dist) * d, rad[i] - 0.5 * delta, rad[j] - 0.5 * delta,
                    Vec3{vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]}};
  };
  auto geometry = [&](int32_t i, int32_t j) __attribute__((always_inline)) {
    return geometry_of(Vec3{px[j] - px[i], py[j] - py[i], pz[j] - pz[i]}, i, j);
  };
  constexpr int kBatch = 128;
  // (the list entries are 32-byte structures, whose fields GCC does not load as strided
  // vectors: what the vectorised passes read of them is first copied into the batch's arrays)
  struct Batch {
    // per touching entry, in list order: its place in the batch, its particles, their
    // materials, their centre distance, its spring before the step (zero for a new contact)
    // [N]; then from pass (b) the overlap over the limit, the updated spring [N], what it adds
    // to body i (ax, ay, az, bx, by, bz) and to body j
    int32_t at[kBatch], ti[kBatch], tj[kBatch];
    int32_t apart[kBatch];  // the places of the entries apart, in list order
    int nt = 0, na = 0;     // the numbers touching and apart
    int32_t tab[kBatch];  // table_'s entry (32-bit: NEON has no 64-bit integer multiply)
    double dx[kBatch], dy[kBatch], dz[kBatch];  // [m], from i to j
    double fx[kBatch], fy[kBatch], fz[kBatch];
    int32_t bad[kBatch];
    double sx[kBatch], sy[kBatch], sz[kBatch];
    double hv[12][kBatch];
  };
  // passes (a) and (b) over the entries [k0, k0 + nb)
  auto pair_batch = [&](std::size_t k0, int nb, Batch& B) __attribute__((always_inline)) {
    // (a) in one scalar pass over the entries: which touch, compacted into the lists of the
    // entries touching and apart (the compaction would not vectorise without AVX-512's
    // compress); then the other inputs of the touching ones only (in a dense bed a third of
    // the listed entries touch: the others' spring and materials are not read)
    int nt = 0, na = 0;
    for (int q = 0; q < nb; ++q) {
      const PairEntry& e = pe[k0 + q];
      const int32_t i = e.i, j = e.j;
      const double dx = px[j] - px[i], dy = py[j] - py[i], dz = pz[j] - pz[i];
      const double rs = rad[i] + rad[j];
      const bool touch = dx * dx + dy * dy + dz * dz < rs * rs;
      B.apart[na] = q;
      B.at[nt] = q;
      B.ti[nt] = i;
      B.tj[nt] = j;
      B.dx[nt] = dx;
      B.dy[nt] = dy;
      B.dz[nt] = dz;
      nt += touch;
      na += !touch;
    }
    B.nt = nt;
    B.na = na;
    for (int m = 0; m < nt; ++m) {
      const std::size_t k = k0 + std::size_t(B.at[m]);
      const Vec3 f = select(popen[k] != 0, pe[k].s.f, Vec3{});  // a new contact's spring starts at zero
      B.tab[m] = int32_t(mat[B.ti[m]] * nm_i + mat[B.tj[m]]);
      B.fx[m] = f.x;
      B.fy[m] = f.y;
      B.fz[m] = f.z;
    }
    // (b) the contacts of the touching entries, vectorised by the compiler at -O3 (not with
    // omp simd: it turns the inlined aggregates into per-lane arrays in memory, which blocks it)
    for (int m = 0; m < nt; ++m) {
      const int32_t i = B.ti[m], j = B.tj[m];
      const Geometry q = geometry_of(Vec3{B.dx[m], B.dy[m], B.dz[m]}, i, j);
      B.bad[m] = q.delta > max_overlap * std::min(rad[i], rad[j]);
      const Vec3 wi{wx[i], wy[i], wz[i]}, wj{wx[j], wy[j], wz[j]};
      const Vec3 vrel = q.dv + cross(q.ai * wi + q.aj * wj, q.n);
      const double twist = 0.5 * h * dot(wi + wj, q.n);
      const ContactConst c = pair_const<L>(table[B.tab[m]], rad[i], rad[j], mass[i], mass[j],
                                           shear_ratio);
      Spring s{Vec3{B.fx[m], B.fy[m], B.fz[m]}};
      Vec3 ft;
      double fn;
      const Vec3 F = contact_force<L>(c, q.delta, q.n, vrel, twist, h, s, ft, fn);
      const double imi = invm[i], imj = invm[j];
      const Vec3 tq = cross(q.n, ft);  // torque per unit lever arm, same sign on both bodies
      const double ci = q.ai * invI[i], cj = q.aj * invI[j];
      B.sx[m] = s.f.x;
      B.sy[m] = s.f.y;
      B.sz[m] = s.f.z;
      B.hv[0][m] = F.x * imi;
      B.hv[1][m] = F.y * imi;
      B.hv[2][m] = F.z * imi;
      B.hv[3][m] = ci * tq.x;
      B.hv[4][m] = ci * tq.y;
      B.hv[5][m] = ci * tq.z;
      B.hv[6][m] = -(F.x * imj);
      B.hv[7][m] = -(F.y * imj);
      B.hv[8][m] = -(F.z * imj);
      B.hv[9][m] = cj * tq.x;
      B.hv[10][m] = cj * tq.y;
      B.hv[11][m] = cj * tq.z;
    }
  };
  // Pass (c) over the pairs [k0, k1), batch by batch in list order: an entry apart closes its
  // contact; a touching one over the overlap limit stops the pass and is returned; an open one
  // stores its spring, records the event of a new contact and gives its two records to
  // open(k, i, j, hi, hj). Returns kNone when every entry passed.
  auto pair_range = [&](std::size_t k0, std::size_t k1, ThreadEvents& ev,
                        auto&& open) -> int64_t {
    // (local copies of the closure's pointers: through the closure the compiler reloads them
    // after every store of the loop below, which may alias anything it cannot see)
    PairEntry* const entries = pairs_.data();
    uint8_t* const opened = popen;
    Batch B;
    for (std::size_t b0 = k0; b0 < k1; b0 += kBatch) {
      const int nb = int(std::min<std::size_t>(kBatch, k1 - b0));
      pair_batch(b0, nb, B);
      // the touching entries in list order, up to one over the overlap limit (the pass stops
      // there: the entries from it on are left as they are)
      int stop = nb;
      for (int m = 0; m < B.nt; ++m) {
        if (B.bad[m]) {
          stop = B.at[m];
          break;
        }
        const std::size_t k = b0 + std::size_t(B.at[m]);
        PairEntry& e = entries[k];
        if (!opened[k]) {
          opened[k] = 1;
          const Geometry g = geometry(e.i, e.j);
          const Vec3 xi{px[e.i], py[e.i], pz[e.i]};
          ev.pp.push_back({int64_t(k), CollisionEvent{t, xi + g.ai * g.n, dot(g.dv, g.n),
                                                      p_.id[e.i], p_.id[e.j]}});
        }
        e.s.f = Vec3{B.sx[m], B.sy[m], B.sz[m]};
        open(k, e.i, e.j,
             Half{B.hv[0][m], B.hv[1][m], B.hv[2][m], B.hv[3][m], B.hv[4][m], B.hv[5][m]},
             Half{B.hv[6][m], B.hv[7][m], B.hv[8][m], B.hv[9][m], B.hv[10][m], B.hv[11][m]});
      }
      // then the entries apart before the stop: an open contact closes (they add nothing,
      // so their order does not matter; two lists, not one test per entry that would mispredict)
      for (int a = 0; a < B.na && B.apart[a] < stop; ++a) {
        const std::size_t k = b0 + std::size_t(B.apart[a]);
        if (opened[k]) { opened[k] = 0; entries[k].s = Spring{}; }
      }
      if (stop < nb) return int64_t(b0) + stop;
    }
    return kNone;
  };
  // wall entry k: its record
  auto wall = [&](std::size_t k, ThreadEvents& ev, Half& out) __attribute__((always_inline)) -> int {
    WallEntry& e = wpairs_[k];
    const int32_t i = e.i;
    const Wall& W = walls_[e.w];
    const Vec3 xi{p_.px[i], p_.py[i], p_.pz[i]};
    Vec3 nw_;
    double gm = 1.0;
    const double dist = W.distance(xi, &nw_, &gm);
    const double delta = p_.rad[i] - dist;
    if (delta <= 0.0) {
      if (e.active) { e.active = false; e.s = Spring{}; }
      return kApart;
    }
    if (delta > max_overlap_ * p_.rad[i]) return kBad;
    const Vec3 n = -nw_;  // from the particle towards the wall
    const double ai = p_.rad[i] - 0.5 * delta;
    const Vec3 wi{p_.wx[i], p_.wy[i], p_.wz[i]};
    const Vec3 v{p_.vx[i], p_.vy[i], p_.vz[i]};
    const Vec3 vrel = v + ai * cross(wi, n);
    if (!e.active) {
      e.active = true;
      e.s = Spring{};
      ev.pw.push_back({int64_t(k), WallEvent{t, xi + ai * n, dot(v, n), p_.id[i], e.w}});
    }
    const double twist = 0.5 * h * dot(wi, n);
    const ContactConst c = wall_const<L>(table_[p_.mat[i] * nm + W.material], p_.rad[i],
                                         p_.mass[i], shear_ratio_);
    Vec3 ft;
    double fn;
    Vec3 F = contact_force<L>(c, delta, n, vrel, twist, h, e.s, ft, fn);
    // Conservative wall: the elastic normal force is -dU/dx with U(delta = r - sdf(x)), i.e.
    // f_n(delta) grad(sdf), whose length is f_n |grad sdf|; the trilinear gradient is not a
    // unit vector, and using the unit normal alone would make the force non-conservative
    // (energy pumped into a particle bouncing in a bore). Planes: |grad| = 1, unchanged.
    if (gm != 1.0) F -= ((gm - 1.0) * fn) * n;
    const double imi = p_.invm[i];
    const Vec3 tq = cross(n, ft);
    const double ci = ai * p_.invI[i];
    out = Half{F.x * imi, F.y * imi, F.z * imi, ci * tq.x, ci * tq.y, ci * tq.z};
    return kOpen;
  };
  // (the sums' pointers by value: a byte store, which may alias anything, would otherwise
  // make the compiler reload them through the system before every addition)
  double* const __restrict ax = p_.ax.data();
  double* const __restrict ay = p_.ay.data();
  double* const __restrict az = p_.az.data();
  double* const __restrict bx = p_.bx.data();
  double* const __restrict by = p_.by.data();
  double* const __restrict bz = p_.bz.data();
  auto add = [ax, ay, az, bx, by, bz](int32_t i, const Half& r) {
    ax[i] += r.ax; ay[i] += r.ay; az[i] += r.az;
    bx[i] += r.bx; by[i] += r.by; bz[i] += r.bz;
  };
  auto put = [ax, ay, az, bx, by, bz](int32_t i, const Half& r) {
    ax[i] = r.ax; ay[i] = r.ay; az[i] = r.az;
    bx[i] = r.bx; by[i] = r.by; bz[i] = r.bz;
  };
  // an open pair's two records added at once (pair_range's open callback)
  auto add_both = [add](std::size_t, int32_t i, int32_t j, const Half& hi, const Half& hj) {
    add(i, hi);
    add(j, hj);
  };

  if (nt == 1) {
    ThreadEvents& ev = tev_[0];
    ev.pp.clear();
    ev.pw.clear();
    for (const int32_t i : members_) put(i, Half{});
    bad_pp = pair_range(0, np, ev, add_both);
    Half hi;
    for (std::size_t k = 0; k < nw && bad_pp == kNone; ++k) {
      const int st = wall(k, ev, hi);
      if (st == kBad) { bad_pw = int64_t(k); break; }
      if (st == kOpen) add(wpairs_[k].i, hi);
    }
  } else {
    Half* __restrict hp = half_.data();
    const uint8_t* __restrict shared = is_shared_.data();
    // (1) block t of the split (split_pass): its members' sums start from zero, then its pairs
    // and its wall entries in list order add at once to the particles of the block, as the
    // one-thread pass does; a contact with a shared particle writes its record instead.
    auto stage1 = [&](int t, ThreadEvents& ev, int64_t& bpp, int64_t& bpw) {
      for (int32_t m = mcut_[t]; m < mcut_[t + 1]; ++m) put(members_[m], Half{});
      int64_t bad = kNone;
      for (int32_t g = seg_off_[t]; g < seg_off_[t + 1] && bad == kNone; ++g) {
        const Segment& seg = segs_[g];
        if (seg.shared)
          bad = pair_range(seg.k0, seg.k1, ev,
                           [shared, hp, add](std::size_t k, int32_t i, int32_t j, const Half& hi,
                                             const Half& hj) {
                             if (shared[i]) hp[2 * k] = hi;
                             else add(i, hi);
                             if (shared[j]) hp[2 * k + 1] = hj;
                             else add(j, hj);
                           });
        else
          bad = pair_range(seg.k0, seg.k1, ev, add_both);
      }
      if (bad != kNone) {
        bpp = std::min(bpp, bad);  // the first of this block; the lowest over the blocks counts
        return;
      }
      Half hi;
      for (int32_t q = woff_[t]; q < woff_[t + 1]; ++q) {
        const std::size_t k = std::size_t(wsplit_[q]);
        const int st = wall(k, ev, hi);
        if (st == kBad) {
          bpw = std::min(bpw, int64_t(k));
          return;
        }
        if (st != kOpen) continue;
        const int32_t i = wpairs_[k].i;
        if (shared[i]) hp[2 * np + k] = hi;
        else add(i, hi);
      }
    };
    // (2) each shared member's sum of its records in the one-thread order (pairs, then walls,
    // each in list order); the record of a contact apart after this pass is skipped (not added
    // as a zero, which would change the bits of a sum -0)
    const int32_t* __restrict off = inc_off_.data();
    const int32_t* __restrict inc = inc_.data();
    const std::size_t npr = 2 * np;
    auto stage2 = [&](std::size_t s0, std::size_t s1) {
      for (std::size_t s = s0; s < s1; ++s) {
        const int32_t m = shared_[s];
        Half sum{0, 0, 0, 0, 0, 0};
        for (int32_t q = off[m]; q < off[m + 1]; ++q) {
          const std::size_t r = std::size_t(inc[q]);
          if (!(r < npr ? popen[r / 2] != 0 : wpairs_[r - npr].active)) continue;
          const Half& rec = hp[r];
          sum.ax += rec.ax; sum.ay += rec.ay; sum.az += rec.az;
          sum.bx += rec.bx; sum.by += rec.by; sum.bz += rec.bz;
        }
        put(members_[m], sum);
      }
    };
    // thread th of nt: its block, then (after the barrier) the shared members among its
    // particles; the time of each stage, not the wait, sets the balance of the next split
    // (split_pass; stage 2 with the team's kicks)
    auto thread_part = [&](int th, auto&& barrier, int64_t& bpp, int64_t& bpw) {
      tev_[th].pp.clear();
      tev_[th].pw.clear();
      const double t0 = omp_get_wtime();
      stage1(th, tev_[th], bpp, bpw);
      block_time_[th] += omp_get_wtime() - t0;
      barrier();
      const double t1 = omp_get_wtime();
      stage2(std::size_t(scut_[th]), std::size_t(scut_[th + 1]));
      if (team) kick_time_[th] += omp_get_wtime() - t1;
    };
    if (team) {
      thread_part(team->thread, [&] { team->barrier->wait(); }, team->bad_pp[team->thread],
                  team->bad_pw[team->thread]);
      return;
    }
#pragma omp parallel num_threads(nt) reduction(min : bad_pp, bad_pw)
    {
      const int th = omp_get_thread_num(), T = omp_get_num_threads();
      if (T == nt) {
        thread_part(th, [] {
#pragma omp barrier
        }, bad_pp, bad_pw);
      } else if (th == 0) {  // fewer threads than asked for: the blocks one after the other
        for (int t = 0; t < nt; ++t) {
          tev_[t].pp.clear();
          tev_[t].pw.clear();
          stage1(t, tev_[t], bad_pp, bad_pw);
        }
        stage2(0, shared_.size());
      }
    }
  }
  forces_finish(step_index, nt, bad_pp, bad_pw);
}

void System::count_collisions(int nt, int32_t i0, int32_t i1) {
  // the new contacts of a pass that passed, counted on the particles [i0, i1) alone: in a team
  // each thread counts its own before its next drift, whose crossing records read them
  for (int th = 0; th < nt; ++th)
    for (const auto& [k, c] : tev_[th].pp) {
      const int32_t i = pairs_[k].i, j = pairs_[k].j;
      if (i >= i0 && i < i1) ++p_.ncoll[i];
      if (j >= i0 && j < i1) ++p_.ncoll[j];
    }
}

void System::forces_finish(int64_t step_index, int nt, int64_t bad_pp, int64_t bad_pw,
                           bool counted) {
  if (nt > 1) {
    // a block's wall entries are those of its particles: the new wall contacts in list order
    std::vector<std::pair<int64_t, WallEvent>>& pw0 = tev_[0].pw;
    for (int t = 1; t < nt; ++t) pw0.insert(pw0.end(), tev_[t].pw.begin(), tev_[t].pw.end());
    std::sort(pw0.begin(), pw0.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (int t = 1; t < nt; ++t) tev_[t].pw.clear();
  }
  // events and counters in list order, up to the first contact over the limit (a serial
  // pass stops there, before the walls)
  for (int th = 0; th < nt; ++th)
    for (const auto& [k, c] : tev_[th].pp) {
      if (k >= bad_pp) break;
      collisions.push_back(c);
      if (!counted) {
        ++p_.ncoll[pairs_[k].i];
        ++p_.ncoll[pairs_[k].j];
      }
      ++stats_.contacts_pp;
    }
  if (bad_pp != kNone) {
    const PairEntry& e = pairs_[bad_pp];
    const int32_t i = e.i, j = e.j;
    const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
    const double delta = p_.rad[i] + p_.rad[j] - std::sqrt(norm2(d));
    unstable(step_index + 1, p_.id[i],
             "overlap with particle " + std::to_string(p_.id[j]) + " is " +
                 std::to_string(delta / std::min(p_.rad[i], p_.rad[j])) +
                 " of the smaller radius (limit " + std::to_string(max_overlap_) + ")");
  }
  for (int th = 0; th < nt; ++th)
    for (const auto& [k, c] : tev_[th].pw) {
      if (k >= bad_pw) break;
      wall_events.push_back(c);
      ++p_.nwall[wpairs_[k].i];
      ++stats_.contacts_pw;
    }
  if (bad_pw != kNone) {
    const WallEntry& e = wpairs_[bad_pw];
    const int32_t i = e.i;
    const Wall& W = walls_[e.w];
    const double delta = p_.rad[i] - W.distance({p_.px[i], p_.py[i], p_.pz[i]}, nullptr);
    unstable(step_index + 1, p_.id[i],
             "overlap with wall '" + W.name + "' is " + std::to_string(delta / p_.rad[i]) +
                 " of the radius (limit " + std::to_string(max_overlap_) + ")");
  }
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
  sync_history();
  std::unordered_map<int64_t, int32_t> at;
  for (std::size_t i = 0; i < p_.size(); ++i) at[p_.id[i]] = int32_t(i);
  return for_law(law_, [&](auto law) {
    constexpr LawKind L = decltype(law)::value;
    double e = 0;
    for (const auto& [key, s] : pp_hist_) {
      const int32_t i = at.at(int64_t(key >> 32)), j = at.at(int64_t(key & 0xffffffffull));
      e += stored_energy_pair<L>(i, j, s);
    }
    for (const auto& [key, s] : pw_hist_) {
      const int32_t i = at.at(int64_t(key >> 12)), w = int32_t(key & 0xfffull);
      e += stored_energy_wall<L>(i, w, s);
    }
    return e;
  });
}

// the kernels of every compiled law (used by the stepping, the scheduler and the look-ahead)
#define POWDERSTREAM_INSTANTIATE(e, name, id)                                                   \
  template void System::compute_forces<LawKind::e>(int64_t, const TeamPass*);                 \
  template double System::stored_energy_pair<LawKind::e>(int32_t, int32_t, const Spring&) const; \
  template double System::stored_energy_wall<LawKind::e>(int32_t, int32_t, const Spring&) const;
POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_INSTANTIATE)
#undef POWDERSTREAM_INSTANTIATE

}  // namespace powderstream::dem
