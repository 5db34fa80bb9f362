// SPDX-License-Identifier: GPL-3.0-or-later
// Checkpoint serialisation: the full dynamic state of a System as named flat arrays and back.
#include "dem/system.hpp"

#include <algorithm>
#include <string>

namespace powderstream::dem {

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
  sync_history();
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
  hist_inline_ = false;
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
  for (std::size_t k = 0; k < vp.size(); k += 2) pairs_.push_back({vp[k], vp[k + 1], {}});
  for (std::size_t k = 0; k < vw.size(); k += 2) wpairs_.push_back({vw[k], vw[k + 1], false, {}});
  refresh_members();
  lists_valid_ = cnt[8] != 0;
  la_len_ = cnt[9];
  disp_ = par[4];
}

}  // namespace powderstream::dem
