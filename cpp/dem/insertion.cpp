// SPDX-License-Identifier: GPL-3.0-or-later
// Insertion (scheduled, exact to the contact step) and removal (box faces, absorbing walls,
// escaped centres): identical in both stepping modes.
#include "dem/plane_crossings.hpp"
#include "dem/system.hpp"

#include <cmath>
#include <limits>

namespace powderstream::dem {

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
      if (gone.empty()) release_history();  // (before any particle moves)
      gone.push_back(p_.id[i]);
      p_.swap_remove(i);
    } else {
      ++i;
    }
  }
  forget(gone);
}

void System::remove_ids(const std::vector<int64_t>& ids, int32_t boundary) {
  // particles taken out by the caller (captured in the melt pool), recorded under `boundary`
  if (ids.empty()) return;
  std::vector<int64_t> want(ids);
  std::sort(want.begin(), want.end());
  std::vector<int64_t> gone;
  std::size_t i = 0;
  while (i < p_.size()) {
    if (std::binary_search(want.begin(), want.end(), p_.id[i])) {
      removals.push_back({time(), boundary, p_.id[i], {p_.px[i], p_.py[i], p_.pz[i]},
                          {p_.vx[i], p_.vy[i], p_.vz[i]}, p_.rad[i], p_.ncoll[i]});
      ++removed_by_[boundary];
      ++stats_.removed;
      if (gone.empty()) release_history();  // (before any particle moves)
      gone.push_back(p_.id[i]);
      p_.swap_remove(i);
    } else {
      ++i;
    }
  }
  forget(gone);
}

void System::forget(std::vector<int64_t>& gone) {
  if (!gone.empty()) {
    release_history();  // (done before the removal moved particles; the lists name removed ones)
    lists_valid_ = false;
    std::sort(gone.begin(), gone.end());
    auto dead = [&](int64_t a) { return std::binary_search(gone.begin(), gone.end(), a); };
    std::erase_if(pp_hist_, [&](const auto& kv) {
      return dead(int64_t(kv.first >> 32)) || dead(int64_t(kv.first & 0xffffffffull));
    });
    std::erase_if(pw_hist_, [&](const auto& kv) { return dead(int64_t(kv.first >> 12)); });
  }
}

}  // namespace powderstream::dem
