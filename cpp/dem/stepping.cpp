// SPDX-License-Identifier: GPL-3.0-or-later
// Time stepping: the advance loop (aligned flight intervals, insertion and removal at their
// boundaries), the global mode's interval and the velocity-Verlet kernels.
#include "dem/plane_crossings.hpp"
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>

namespace powderstream::dem {

namespace {
// v += h/2 a, x += h v over [i0, i1), a = g + F_ext/m + a_contact; returns max |v|^2. A free
// function over restrict pointers, branch-free, so that it vectorises at any width (the max
// reduction is exact: its order does not change the result).
double kick_drift_update(std::size_t i0, std::size_t i1, double h, double gx, double gy, double gz,
                         const double* __restrict invm, const double* __restrict ex,
                         const double* __restrict ey, const double* __restrict ez,
                         const double* __restrict ax, const double* __restrict ay,
                         const double* __restrict az, double* __restrict px, double* __restrict py,
                         double* __restrict pz, double* __restrict vx, double* __restrict vy,
                         double* __restrict vz) {
  const double hh = 0.5 * h;
  double vmax2 = 0.0;
#pragma omp simd reduction(max : vmax2)
  for (std::size_t i = i0; i < i1; ++i) {
    const double im = invm[i];
    const double vhx = vx[i] + hh * (gx + ex[i] * im + ax[i]);
    const double vhy = vy[i] + hh * (gy + ey[i] * im + ay[i]);
    const double vhz = vz[i] + hh * (gz + ez[i] * im + az[i]);
    vx[i] = vhx; vy[i] = vhy; vz[i] = vhz;
    px[i] = px[i] + h * vhx; py[i] = py[i] + h * vhy; pz[i] = pz[i] + h * vhz;
    vmax2 = std::max(vmax2, vhx * vhx + vhy * vhy + vhz * vhz);
  }
  return vmax2;
}

// The second half-kick of one step and the whole first half of the next, in one pass over
// [i0, i1): v += h/2 a twice (the same a: no force pass between them), then x += h v; returns
// max |v|^2. Each addition is the one the two passes would make, so the same bits.
double kick_kick_drift_update(std::size_t i0, std::size_t i1, double h, double gx, double gy,
                              double gz, const double* __restrict invm,
                              const double* __restrict ex, const double* __restrict ey,
                              const double* __restrict ez, const double* __restrict ax,
                              const double* __restrict ay, const double* __restrict az,
                              double* __restrict px, double* __restrict py, double* __restrict pz,
                              double* __restrict vx, double* __restrict vy, double* __restrict vz) {
  const double hh = 0.5 * h;
  double vmax2 = 0.0;
#pragma omp simd reduction(max : vmax2)
  for (std::size_t i = i0; i < i1; ++i) {
    const double im = invm[i];
    const double kx = hh * (gx + ex[i] * im + ax[i]);
    const double ky = hh * (gy + ey[i] * im + ay[i]);
    const double kz = hh * (gz + ez[i] * im + az[i]);
    const double vhx = (vx[i] + kx) + kx, vhy = (vy[i] + ky) + ky, vhz = (vz[i] + kz) + kz;
    vx[i] = vhx; vy[i] = vhy; vz[i] = vhz;
    px[i] = px[i] + h * vhx; py[i] = py[i] + h * vhy; pz[i] = pz[i] + h * vhz;
    vmax2 = std::max(vmax2, vhx * vhx + vhy * vhy + vhz * vhz);
  }
  return vmax2;
}

// v += h/2 a over [0, n) (the second half-kick of every particle), vectorisable as above.
void kick_update(std::size_t i0, std::size_t i1, double hh, double gx, double gy, double gz,
                 const double* __restrict invm, const double* __restrict ex,
                 const double* __restrict ey, const double* __restrict ez,
                 const double* __restrict ax, const double* __restrict ay,
                 const double* __restrict az, double* __restrict vx, double* __restrict vy,
                 double* __restrict vz) {
#pragma omp simd
  for (std::size_t i = i0; i < i1; ++i) {
    const double im = invm[i];
    vx[i] += hh * (gx + ex[i] * im + ax[i]);
    vy[i] += hh * (gy + ey[i] * im + ay[i]);
    vz[i] += hh * (gz + ez[i] * im + az[i]);
  }
}
}  // namespace

double System::kick_drift_range(std::size_t i0, std::size_t i1, int64_t step_index,
                                std::vector<Crossing>& buf) {
  // The first half of velocity Verlet for the particles [i0, i1): v += h/2 a(x_n); x += h v;
  // returns their largest |v|^2. Two passes, as free_flight: the plane-crossing test from the
  // old state (the same arithmetic as the update, rare hits recorded from the exact path),
  // then the branch-free update.
  const double h = h_, hh = 0.5 * h_;
  const double t0 = double(step_index) * h_;
  const int32_t np = int32_t(planes_.size());
  if (np) {
    for (std::size_t i = i0; i < i1; ++i) {
      const double im = p_.invm[i];
      const double a0z = g_.z + p_.ez[i] * im + p_.az[i];
      const double z1 = p_.pz[i] + h * (p_.vz[i] + hh * a0z);
      const int32_t s = p_.slot[i];
      if ((s < np && z1 >= planes_[s]) || (s > 0 && z1 < planes_[s - 1])) {
        const Vec3 a0{g_.x + p_.ex[i] * im + p_.ax[i], g_.y + p_.ey[i] * im + p_.ay[i], a0z};
        const int32_t sn = slot_of(z1, false);
        record_crossings(buf, int32_t(i), s, sn, {p_.px[i], p_.py[i], p_.pz[i]},
                         {p_.vx[i], p_.vy[i], p_.vz[i]}, a0, t0, h);
        p_.slot[i] = sn;
      }
    }
  }
  return kick_drift_update(i0, i1, h, g_.x, g_.y, g_.z, p_.invm.data(), p_.ex.data(),
                           p_.ey.data(), p_.ez.data(), p_.ax.data(), p_.ay.data(), p_.az.data(),
                           p_.px.data(), p_.py.data(), p_.pz.data(), p_.vx.data(), p_.vy.data(),
                           p_.vz.data());
}

void System::kick_range(std::size_t i0, std::size_t i1) {
  // the second half-kick v += h/2 a(x_{n+1}) of the particles [i0, i1)
  kick_update(i0, i1, 0.5 * h_, g_.x, g_.y, g_.z, p_.invm.data(), p_.ex.data(), p_.ey.data(),
              p_.ez.data(), p_.ax.data(), p_.ay.data(), p_.az.data(), p_.vx.data(), p_.vy.data(),
              p_.vz.data());
}

double System::kick_kick_drift_range(std::size_t i0, std::size_t i1) {
  return kick_kick_drift_update(i0, i1, h_, g_.x, g_.y, g_.z, p_.invm.data(), p_.ex.data(),
                                p_.ey.data(), p_.ez.data(), p_.ax.data(), p_.ay.data(),
                                p_.az.data(), p_.px.data(), p_.py.data(), p_.pz.data(),
                                p_.vx.data(), p_.vy.data(), p_.vz.data());
}

void System::kick_drift_all_spin_members(int64_t step_index) {
  // First half of velocity Verlet for every particle (kick_drift_range) and for the list
  // members omega += h/2 T/I, in the same parallel region (other arrays: no barrier between
  // them; one wake-up of the team per half step, not two). Static partition over threads
  // (deterministic); serial below 8192 particles, where a parallel region costs more than it
  // saves.
  const std::size_t n = p_.size();
  const int nt = particle_threads();
  if (int(tbuf_.size()) < nt) tbuf_.resize(nt);
  const std::size_t nm = members_.size();
  double vmax2 = 0.0;
  if (nt == 1) {
    vmax2 = kick_drift_range(0, n, step_index, tbuf_[0]);
    kick_spin_range(0, nm);
  } else {
#pragma omp parallel num_threads(nt) reduction(max : vmax2)
    {
      const int t = omp_get_thread_num(), T = omp_get_num_threads();
      vmax2 = std::max(vmax2, kick_drift_range(n * t / T, n * (t + 1) / T, step_index, tbuf_[t]));
      kick_spin_range(nm * t / T, nm * (t + 1) / T);
    }
  }
  disp_ += h_ * std::sqrt(vmax2);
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
    const int nt = particle_threads();
    const std::size_t nm = members_.size();
#pragma omp parallel num_threads(nt) if (nt > 1)
    {
      const int t = omp_get_thread_num(), T = omp_get_num_threads();
      kick_range(n * t / T, n * (t + 1) / T);
      kick_spin_range(nm * t / T, nm * (t + 1) / T);  // the members' spin in the same region
    }
  } else {
    for (const int32_t i : members_) {
      const double im = p_.invm[i];
      p_.vx[i] += hh * (g_.x + p_.ex[i] * im + p_.ax[i]);
      p_.vy[i] += hh * (g_.y + p_.ey[i] * im + p_.ay[i]);
      p_.vz[i] += hh * (g_.z + p_.ez[i] * im + p_.az[i]);
    }
    kick_spin_members();
  }
}

void System::kick_spin_members() {
  // omega += h/2 T/I for the list members (the others carry no torque); static partition
  // over threads for a dense list.
  const std::size_t nm = members_.size();
  const int nt = nm > 8192 ? omp_get_max_threads() : 1;
#pragma omp parallel num_threads(nt) if (nt > 1)
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    kick_spin_range(nm * t / T, nm * (t + 1) / T);
  }
}

void System::kick_spin_range(std::size_t m0, std::size_t m1, bool twice) {
  // omega += h/2 T/I for the members [m0, m1); twice: the end of one step and the start of
  // the next in one pass, each addition as two passes make it (lane-wise: scattered)
  const double hh = 0.5 * h_;
  const int32_t* __restrict mem = members_.data();
  double* __restrict wx = p_.wx.data();
  double* __restrict wy = p_.wy.data();
  double* __restrict wz = p_.wz.data();
  const double* __restrict bx = p_.bx.data();
  const double* __restrict by = p_.by.data();
  const double* __restrict bz = p_.bz.data();
  if (twice) {
    for (std::size_t m = m0; m < m1; ++m) {
      const int32_t i = mem[m];
      const double kx = hh * bx[i], ky = hh * by[i], kz = hh * bz[i];
      wx[i] = (wx[i] + kx) + kx; wy[i] = (wy[i] + ky) + ky; wz[i] = (wz[i] + kz) + kz;
    }
    return;
  }
  for (std::size_t m = m0; m < m1; ++m) {
    const int32_t i = mem[m];
    wx[i] += hh * bx[i]; wy[i] += hh * by[i]; wz[i] += hh * bz[i];
  }
}

template <LawKind L>
int64_t System::team_steps(int64_t s0, int64_t n, bool& whole, bool& drifted) {
  // Steps s0.. of the interval in one parallel region whose threads stay together from step
  // to step, meeting at a SpinBarrier twice a step: after the drift (the list check needs
  // every displacement, the forces every position) and between the force pass's two stages.
  // A thread keeps the same particles and members (split_pass) in every step: once its stage
  // (2) is done, their sums are complete (compute_forces), so it kicks them without waiting
  // for the others, and the kick of one step and the drift of the next need no barrier either
  // (without planes they are one pass). Every result is the same bits as on one thread.
  // Returns the step at which the team stopped: n, or one whose drift is done (drifted) and
  // whose list must be rebuilt. An overlap over the limit throws, after the region, as the
  // pass on its own would. whole: false when the runtime gave fewer threads (nothing done).
  const int nt = omp_get_max_threads();
  forces_prepare(nt);
  if (int(tbuf_.size()) < nt) tbuf_.resize(nt);
  SpinBarrier barrier(nt);
  std::vector<double> vmax2(nt, 0.0);
  std::vector<int64_t> bad_pp(nt, kNone), bad_pw(nt, kNone);
  const double disp0 = disp_, h = h_, skin = skin_;
  const bool fuse = planes_.empty();
  int64_t stop = n;
  bool failed = false;
  double disp = disp0;
#pragma omp parallel num_threads(nt)
  {
    const int th = omp_get_thread_num();
    if (omp_get_num_threads() != nt) {
      if (th == 0) whole = false;
    } else {
      const std::size_t i0 = std::size_t(pcut_[th]), i1 = std::size_t(pcut_[th + 1]);
      const std::size_t m0 = std::size_t(pmcut_[th]), m1 = std::size_t(pmcut_[th + 1]);
      const TeamPass pass{th, nt, &barrier, bad_pp.data(), bad_pw.data()};
      double d = disp0;  // each thread's copy of disp_ (the same bits on every thread)
      bool half_done = false;  // this step's first half done with the last step's kick
      for (int64_t s = s0; s < n; ++s) {
        const int64_t idx = step_ + s;
        if (!half_done) {
          const double t0 = omp_get_wtime();
          vmax2[th] = kick_drift_range(i0, i1, idx, tbuf_[th]);
          kick_spin_range(m0, m1);
          kick_time_[th] += omp_get_wtime() - t0;
        }
        barrier.wait();
        double v2 = 0.0;
        for (int t = 0; t < nt; ++t) v2 = std::max(v2, vmax2[t]);
        d += h * std::sqrt(v2);
        if (2.0 * d > skin) {  // every thread decides the same
          if (th == 0) { stop = s; disp = d; }
          break;
        }
        if (th == 0) merge_thread_crossings();  // (the others' next writes come after a barrier)
        bad_pp[th] = bad_pw[th] = kNone;
        compute_forces<L>(idx, &pass);  // (its barrier orders every write of stage (1))
        const int64_t bpp = *std::min_element(bad_pp.begin(), bad_pp.end());
        const int64_t bpw = *std::min_element(bad_pw.begin(), bad_pw.end());
        if (bpp != kNone || bpw != kNone) {
          if (th == 0) { stop = s; disp = d; failed = true; }
          break;
        }
        const double t1 = omp_get_wtime();  // (the balance of the next split, as its stage 2)
        // the events by thread 0 alone; the collision counters by each thread on its own
        // particles, before its drift reads them
        if (th == 0) forces_finish(idx, nt, kNone, kNone, true);
        count_collisions(nt, int32_t(i0), int32_t(i1));
        // the kick, fused with the next step's first half where no plane records crossings
        // (its test reads the velocity between the two)
        half_done = fuse && s + 1 < n;
        if (half_done) {
          vmax2[th] = kick_kick_drift_range(i0, i1);
          kick_spin_range(m0, m1, true);
        } else {
          kick_range(i0, i1);
          kick_spin_range(m0, m1);
        }
        kick_time_[th] += omp_get_wtime() - t1;
        if (th == 0 && s + 1 == n) disp = d;
      }
    }
  }
  if (!whole) return s0;
  disp_ = disp;
  if (stop < n) {
    merge_thread_crossings();  // (the stop's drift)
    if (failed)
      forces_finish(step_ + stop, nt, *std::min_element(bad_pp.begin(), bad_pp.end()),
                    *std::min_element(bad_pw.begin(), bad_pw.end()));
    drifted = true;
  }
  return stop;
}

template <LawKind L>
void System::interval_global(int64_t n) {
  // The history stays inline in the Verlet list from one interval to the next; the id-keyed
  // maps are written only when something needs them (sync_history).
  if (!lists_valid_) rebuild_verlet();
  else if (!hist_inline_) load_history();
  bool team = particle_threads() > 1;  // (a runtime that gives fewer threads: no team)
  // on one thread, without planes to record crossings on, a step's kick and the next step's
  // first half are one pass (as in team_steps)
  const bool fuse = particle_threads() == 1 && planes_.empty();
  bool drifted = false;  // the first half of step s done
  for (int64_t s = 0; s < n; ++s) {
    // on several threads, a team for as long as the list stands (team_steps); the step at
    // which it stopped for a rebuild, its drift done, continues here
    if (team && force_threads() > 1 && n - s > 1) {
      s = team_steps<L>(s, n, team, drifted);
      if (s == n) break;
    }
    const int64_t idx = step_ + s;
    if (!drifted) kick_drift_all_spin_members(idx);
    drifted = false;
    if (2.0 * disp_ > skin_) rebuild_verlet();
    compute_forces<L>(idx);
    if (fuse && s + 1 < n) {
      const double vmax2 = kick_kick_drift_range(0, p_.size());
      kick_spin_range(0, members_.size(), true);
      disp_ += h_ * std::sqrt(vmax2);
      drifted = true;
    } else {
      kick_members_and_all(true);
    }
  }
  stats_.small_updates += n * int64_t(p_.size());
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
  for_law(law_, [&](auto law) { advance_impl<decltype(law)::value>(nsteps, multirate); });
}

}  // namespace powderstream::dem
