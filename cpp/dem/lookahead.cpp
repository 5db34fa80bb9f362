// SPDX-License-Identifier: GPL-3.0-or-later
// The multi-rate look-ahead: which particles can touch a particle or a wall within an interval
// (the contact groups), and where an entering particle must cut the interval.
#include "dem/system.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace powderstream::dem {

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
  sync_history();  // the look-ahead reads the stored energies from the id-keyed maps
  hist_inline_ = false;
  inc_valid_ = false;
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
                                          int32_t(std::max<std::size_t>(i, j)), {}});
    });
  };
  auto member_pairs = [&]() {
    if (!pp_contacts_) return;
    const std::size_t m = members_.size();
    if (m <= 512) {  // all pairs: cheaper than grid queries at the widest deviation
      for (std::size_t a = 0; a < m; ++a)
        for (std::size_t b = a + 1; b < m; ++b)
          if (linked(std::size_t(members_[a]), std::size_t(members_[b])))
            pairs_.push_back({members_[a], members_[b], {}});  // members_ ascending
      return;
    }
    for (const int32_t i : members_) {
      const Vec3 xi = pos(i);
      const double R = p_.rad[i] + rmax + (norm(vel(i) - ub) + vdev_max + dev_[i] + dmax) * H +
                       0.5 * (norm(acc(i) - ab) + adev_max) * H * H + margin;
      sweep_.visit(xi - Vec3{R, R, R}, xi + Vec3{R, R, R}, [&](int32_t j) {
        if (!is_member_[j] || j <= i) return;
        if (linked(std::size_t(i), std::size_t(j))) pairs_.push_back({i, j, {}});
      });
    }
  };
  auto wall_search = [&](std::size_t i) {
    for (std::size_t w = 0; w < walls_.size(); ++w) {
      const Wall& W = walls_[w];
      if (W.absorbing) continue;
      if (wall_reach(W, pos(i), vel(i), acc(i), dev_[i], p_.rad[i], H))
        wpairs_.push_back({int32_t(i), int32_t(w), false, {}});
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
        pairs_.push_back({std::min(i, j), std::max(i, j), {}});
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

#define POWDERSTREAM_INSTANTIATE(e, name, id) \
  template bool System::build_groups<LawKind::e>(int64_t, std::size_t);
POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_INSTANTIATE)
#undef POWDERSTREAM_INSTANTIATE

}  // namespace powderstream::dem
