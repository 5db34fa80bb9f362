// SPDX-License-Identifier: GPL-3.0-or-later
// Pair lists and contact history: the Verlet list of the global mode, the inline history of
// the listed pairs and its write-back to the id-keyed maps.
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <sstream>

namespace powderstream::dem {

void System::load_history() {
  std::size_t found = 0;
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    PairEntry& e = pairs_[k];
    auto it = pp_hist_.find(pp_key(p_.id[e.i], p_.id[e.j]));
    pair_open_[k] = it != pp_hist_.end();
    e.s = pair_open_[k] ? it->second : Spring{};
    found += pair_open_[k];
  }
  for (auto& e : wpairs_) {
    auto it = pw_hist_.find(pw_key(p_.id[e.i], e.w));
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
    for (const auto& e : pairs_) listed[pp_key(p_.id[e.i], p_.id[e.j])] = 1;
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
    for (const auto& e : wpairs_) listed[pw_key(p_.id[e.i], e.w)] = 1;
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
  hist_inline_ = true;
}

void System::sync_history() const {
  // Nothing needs the id-keyed maps while the lists stand (the global mode keeps its Verlet
  // list over many intervals), so they are written only on demand. The keys are the ids of
  // the entries' particles: the particles do not move while the lists hold the history (a
  // rebuild renumbers them after taking the history out, a removal after release_history).
  if (!hist_inline_) return;
  pp_hist_.clear();
  pw_hist_.clear();
  for (std::size_t k = 0; k < pairs_.size(); ++k)
    if (pair_open_[k]) pp_hist_.emplace(pp_key(p_.id[pairs_[k].i], p_.id[pairs_[k].j]), pairs_[k].s);
  for (const auto& e : wpairs_)
    if (e.active) pw_hist_.emplace(pw_key(p_.id[e.i], e.w), e.s);
}

void System::release_history() {
  // the maps take the history over from the lists (before particles move or leave)
  if (!hist_inline_) return;
  sync_history();
  hist_inline_ = false;
}

void System::build_incidence() {
  // Each member's half-records in the order the serial pass added them: its pairs in list
  // order, then its wall entries in list order (see Half in system.hpp). Summing in this
  // order gives the serial pass's bits whatever the thread count.
  const std::size_t nmem = members_.size(), np = pairs_.size(), nw = wpairs_.size();
  midx_.resize(p_.size());
  for (std::size_t m = 0; m < nmem; ++m) midx_[members_[m]] = int32_t(m);
  inc_off_.assign(nmem + 1, 0);
  for (const auto& e : pairs_) { ++inc_off_[midx_[e.i] + 1]; ++inc_off_[midx_[e.j] + 1]; }
  for (const auto& e : wpairs_) ++inc_off_[midx_[e.i] + 1];
  for (std::size_t m = 0; m < nmem; ++m) inc_off_[m + 1] += inc_off_[m];
  inc_.resize(2 * np + nw);
  std::vector<int32_t> cur(inc_off_.begin(), inc_off_.end() - 1);
  for (std::size_t k = 0; k < np; ++k) {
    inc_[cur[midx_[pairs_[k].i]]++] = int32_t(2 * k);
    inc_[cur[midx_[pairs_[k].j]]++] = int32_t(2 * k + 1);
  }
  for (std::size_t k = 0; k < nw; ++k) inc_[cur[midx_[wpairs_[k].i]]++] = int32_t(2 * np + k);
  inc_valid_ = true;
  split_threads_ = 0;
}

namespace {

// Each thread's share of the next split: in proportion to the rate (work per second) at which
// it worked since the last one; equal shares while a thread has no measurement.
std::vector<double> rate_shares(const std::vector<double>& work, const std::vector<double>& time,
                                int nt) {
  std::vector<double> share(nt, 1.0 / nt);
  if (int(time.size()) != nt || int(work.size()) != nt) return share;
  double sum = 0.0;
  for (int t = 0; t < nt; ++t) {
    if (!(time[t] > 0.0 && work[t] > 0.0)) return std::vector<double>(nt, 1.0 / nt);
    share[t] = work[t] / time[t];
    sum += share[t];
  }
  for (int t = 0; t < nt; ++t) share[t] /= sum;
  return share;
}

// cut[t]: the first index of part t when the cumulative work cum (cum[0] = 0, ascending) is
// cut into the shares
template <class Index>
void cut_by_shares(const std::vector<double>& cum, const std::vector<double>& share,
                   std::vector<Index>& cut) {
  const int nt = int(share.size());
  const std::size_t n = cum.size() - 1;
  cut.assign(nt + 1, Index(n));
  cut[0] = 0;
  double acc = 0.0;
  for (int t = 1; t < nt; ++t) {
    acc += share[t - 1];
    const auto at = std::lower_bound(cum.begin(), cum.end(), cum[n] * acc);
    const std::size_t k = std::size_t(at - cum.begin());
    cut[t] = Index(std::clamp(k, std::size_t(cut[t - 1]), n));
  }
}

}  // namespace

void System::split_pass(int nt) {
  // Blocks of work in proportion to the rate each thread worked at since the last split
  // (equal shares at first), each cut back to the start of the run of its first pair's first
  // particle (pairs_ is sorted by i, then j): the pairs of a particle as the first of the two
  // then lie in one block, the block of the particle. The work of a listed pair or wall entry
  // that touches at the present positions is that of a contact; one apart costs its distance
  // test, a small fraction (kApartWork). Touching, not open: after a rebuild from positions
  // alone (a new bed, an import without history) no contact is open yet, and an estimate from
  // the open flags would split by list length. A particle's wall entries count in the run of
  // its pairs (they go to the block of the particle). The rates take in what the count misses
  // (a thread may share its core). The split does not change a bit of the results (every sum
  // keeps the list order), only the balance.
  constexpr double kApartWork = 0.2;
  const std::size_t np = pairs_.size(), nw = wpairs_.size();
  const int32_t n = int32_t(p_.size());
  std::vector<double> wall_work(std::size_t(n) + 1, 0.0);  // by particle, then summed
  for (const auto& e : wpairs_) {
    const int32_t i = e.i;
    const double gap = p_.rad[i] - walls_[e.w].distance({p_.px[i], p_.py[i], p_.pz[i]}, nullptr);
    wall_work[std::size_t(i) + 1] += gap > 0.0 ? 1.0 : kApartWork;
  }
  for (int32_t i = 0; i < n; ++i) wall_work[std::size_t(i) + 1] += wall_work[std::size_t(i)];
  std::vector<double> work(np + 1, 0.0);
  int32_t lo = 0;  // the particles whose wall entries are not yet counted: from lo on
  for (std::size_t k = 0; k < np; ++k) {
    const int32_t i = pairs_[k].i, j = pairs_[k].j;
    const double dx = p_.px[j] - p_.px[i], dy = p_.py[j] - p_.py[i], dz = p_.pz[j] - p_.pz[i];
    const double rs = p_.rad[i] + p_.rad[j];
    work[k + 1] = work[k] + (dx * dx + dy * dy + dz * dz < rs * rs ? 1.0 : kApartWork);
    if (k + 1 == np || pairs_[k + 1].i != i) {  // a run's end: the walls up to the next run
      const int32_t hi = k + 1 == np ? n : pairs_[k + 1].i;
      work[k + 1] += wall_work[std::size_t(hi)] - wall_work[std::size_t(lo)];
      lo = hi;
    }
  }
  cut_by_shares(work, rate_shares(block_work_, block_time_, nt), kcut_);
  icut_.assign(nt + 1, n);
  icut_[0] = 0;
  for (int t = 1; t < nt; ++t) {
    std::size_t& k = kcut_[t];
    while (k > kcut_[t - 1] && k < np && pairs_[k - 1].i == pairs_[k].i) --k;
    icut_[t] = k < np ? pairs_[k].i : n;
  }
  auto first_at_least = [](const std::vector<int32_t>& v, int32_t x) {
    return int32_t(std::lower_bound(v.begin(), v.end(), x) - v.begin());
  };
  mcut_.resize(nt + 1);
  for (int t = 0; t <= nt; ++t) mcut_[t] = first_at_least(members_, icut_[t]);
  // shared: the second particle of a pair in a block before its own
  is_shared_.assign(p_.size(), 0);
  for (int t = 0; t < nt; ++t)
    for (std::size_t k = kcut_[t]; k < kcut_[t + 1]; ++k)
      if (pairs_[k].j >= icut_[t + 1]) is_shared_[pairs_[k].j] = 1;
  shared_.clear();
  for (std::size_t m = 0; m < members_.size(); ++m)
    if (is_shared_[members_[m]]) shared_.push_back(int32_t(m));
  // Each block's runs in segments with and without a shared particle; a stretch without
  // shorter than kMinPlain entries joins the segments around it (a segment ends the pass's
  // batch of 128, so one of a few entries would cost more than the test it saves).
  constexpr std::size_t kMinPlain = 1024;
  segs_.clear();
  seg_off_.assign(nt + 1, 0);
  for (int t = 0; t < nt; ++t) {
    std::vector<Segment> raw;
    for (std::size_t k = kcut_[t]; k < kcut_[t + 1];) {
      std::size_t e = k;
      bool sh = is_shared_[pairs_[k].i] != 0;
      for (; e < kcut_[t + 1] && pairs_[e].i == pairs_[k].i; ++e) sh = sh || is_shared_[pairs_[e].j];
      if (!raw.empty() && raw.back().shared == sh) raw.back().k1 = e;
      else raw.push_back({k, e, sh});
      k = e;
    }
    for (Segment& g : raw)
      if (!g.shared && g.k1 - g.k0 < kMinPlain && raw.size() > 1) g.shared = true;
    const std::size_t first = segs_.size();
    for (const Segment& g : raw) {
      if (segs_.size() > first && segs_.back().shared == g.shared) segs_.back().k1 = g.k1;
      else segs_.push_back(g);
    }
    seg_off_[t + 1] = int32_t(segs_.size());
  }
  // The particles of each thread in the second part of a team step (team_steps): the sums of
  // its shared ones (stage 2), the kick and the next drift. They need not be its block's: every
  // sum but a shared particle's is done before the barrier between the stages, and the thread
  // that kicks a shared particle sums it. So they are cut apart, by their own rates, to balance
  // that part on its own (a block's work is balanced with its first stage: one cut for both
  // would leave each thread waiting at one of the two barriers). The work of a particle's kick
  // and drift is the unit; a shared particle adds kRecordWork per record it sums.
  constexpr double kRecordWork = 3.0;
  std::vector<double> pwork(std::size_t(n) + 1, 0.0);
  for (int32_t i = 0; i < n; ++i) pwork[std::size_t(i) + 1] = 1.0;
  for (const int32_t m : shared_)
    pwork[std::size_t(members_[m]) + 1] += kRecordWork * (inc_off_[m + 1] - inc_off_[m]);
  for (int32_t i = 0; i < n; ++i) pwork[std::size_t(i) + 1] += pwork[std::size_t(i)];
  cut_by_shares(pwork, rate_shares(kick_work_, kick_time_, nt), pcut_);
  pmcut_.resize(nt + 1);
  scut_.resize(nt + 1);
  for (int t = 0; t <= nt; ++t) {
    pmcut_[t] = first_at_least(members_, pcut_[t]);
    scut_[t] = first_at_least(shared_, pmcut_[t]);
  }
  kick_work_.assign(nt, 0.0);
  for (int t = 0; t < nt; ++t) kick_work_[t] = pwork[pcut_[t + 1]] - pwork[pcut_[t]];
  kick_time_.assign(nt, 0.0);
  // wall entries by the block of their particle, in list order within a block
  auto block = [&](int32_t i) {
    return int(std::upper_bound(icut_.begin() + 1, icut_.end() - 1, i) - (icut_.begin() + 1));
  };
  woff_.assign(nt + 1, 0);
  for (const auto& e : wpairs_) ++woff_[block(e.i) + 1];
  for (int t = 0; t < nt; ++t) woff_[t + 1] += woff_[t];
  wsplit_.resize(nw);
  std::vector<int32_t> cur(woff_.begin(), woff_.end() - 1);
  for (std::size_t k = 0; k < nw; ++k) wsplit_[cur[block(wpairs_[k].i)]++] = int32_t(k);
  block_work_.assign(nt, 0.0);
  for (int t = 0; t < nt; ++t) block_work_[t] = work[kcut_[t + 1]] - work[kcut_[t]];
  block_time_.assign(nt, 0.0);
  split_threads_ = nt;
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
  inc_valid_ = false;  // built by the first force pass on several threads (build_incidence)
  pair_open_.assign(pairs_.size(), 0);  // (set by load_history or carry_history)
}

void System::rebuild_verlet() {
  // Verlet list with cut-off r_i + r_j + skin: valid while every particle moved less than
  // skin/2 since the build (accumulated bound disp_ on the largest per-step displacement).
  const std::size_t n = p_.size();
  // The open contacts go from the old lists to the new ones by particle index (through the
  // renumbering) when the lists hold the history; otherwise the id-keyed maps hold it
  // (load_history). The same springs either way; this one needs no hashing.
  const bool carry = hist_inline_;
  std::vector<OpenContact> open_pp, open_pw;
  if (carry) {
    for (std::size_t k = 0; k < pairs_.size(); ++k)
      if (pair_open_[k]) open_pp.push_back({pairs_[k].i, pairs_[k].j, pairs_[k].s});
    for (const auto& e : wpairs_)
      if (e.active) open_pw.push_back({e.i, e.w, e.s});
  }
  hist_inline_ = false;
  inc_valid_ = false;
  pairs_.clear();
  wpairs_.clear();
  double rmax = 0;
  for (std::size_t i = 0; i < n; ++i) rmax = std::max(rmax, p_.rad[i]);
  std::vector<int32_t> now;  // the new index of each old particle index (empty: the same)
  if (pp_contacts_) {
    grid_.build(p_.px.data(), p_.py.data(), p_.pz.data(), n, 2 * rmax + skin_);
    if (n >= kSortMin) {
      // renumber the particles in cell order (z, y, x): the contacts of a particle then lie
      // in nearby memory, and a contiguous range of particles is a slab of space, which the
      // force pass on several threads needs (forces.cpp). The order depends only on the
      // positions, so the results stay the same on any thread count.
      const std::vector<int32_t>& order = grid_.order();
      if (carry) {
        now.resize(n);
        for (std::size_t k = 0; k < n; ++k) now[order[k]] = int32_t(k);
      }
      p_.permute(order);
      grid_.renumbered();
      la_grid_ = false;
    }
    auto listed = [&](std::vector<PairEntry>& out) {
      return [&](int32_t i, int32_t j) {
        const Vec3 d{p_.px[j] - p_.px[i], p_.py[j] - p_.py[i], p_.pz[j] - p_.pz[i]};
        const double c = p_.rad[i] + p_.rad[j] + skin_;
        if (norm2(d) < c * c) out.push_back({std::min(i, j), std::max(i, j), {}});
      };
    };
    auto by_pair = [](const PairEntry& a, const PairEntry& b) {
      return a.i != b.i ? a.i < b.i : a.j < b.j;
    };
    const int nt = n >= kSortMin ? particle_threads() : 1;
    if (nt == 1) {
      grid_.for_each_pair(listed(pairs_));
      std::sort(pairs_.begin(), pairs_.end(), by_pair);
    } else {
      // renumbered: a pair's first particle lies in the cell the grid finds it from, so the
      // pairs from consecutive ranges of cells have consecutive ranges of first particles; each
      // thread lists and sorts those of its range, and the ranges joined are the sorted list
      std::vector<std::vector<PairEntry>>& part = pair_parts_;  // (capacity kept)
      if (int(part.size()) < nt) part.resize(nt);
      std::vector<std::size_t> at(nt + 1, 0);
#pragma omp parallel num_threads(nt)
      {
        const int t = omp_get_thread_num(), T = omp_get_num_threads();
        const int32_t ni = int32_t(n);
        part[t].clear();
        grid_.for_each_pair(listed(part[t]), grid_.cell_at(int32_t(int64_t(ni) * t / T)),
                            grid_.cell_at(int32_t(int64_t(ni) * (t + 1) / T)));
        std::sort(part[t].begin(), part[t].end(), by_pair);
#pragma omp barrier
#pragma omp single
        {
          // (the T threads that run, which OpenMP may make fewer than nt: their parts only)
          for (int q = 0; q < T; ++q) at[q + 1] = at[q] + part[q].size();
          pairs_.resize(at[T]);
        }
        std::copy(part[t].begin(), part[t].end(), pairs_.begin() + std::ptrdiff_t(at[t]));
      }
    }
  }
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    if (walls_[w].absorbing) continue;
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 xi{p_.px[i], p_.py[i], p_.pz[i]};
      if (walls_[w].lower_bound(xi) - p_.rad[i] >= walls_[w].lipschitz * skin_) continue;
      const double d = walls_[w].distance(xi, nullptr) - p_.rad[i];
      if (d < walls_[w].lipschitz * skin_) wpairs_.push_back({int32_t(i), int32_t(w), false, {}});
    }
  }
  refresh_members();
  if (carry) carry_history(open_pp, open_pw, now);
  else load_history();
  disp_ = 0.0;
  lists_valid_ = true;
  ++stats_.rebuilds;
}

void System::carry_history(const std::vector<OpenContact>& open_pp,
                           const std::vector<OpenContact>& open_pw,
                           const std::vector<int32_t>& now) {
  // The new lists are sorted: pairs by (i, j), wall entries by (wall, i). Each open contact
  // of the old lists is found by binary search in the run of its first particle (its wall)
  // and keeps its spring.
  const std::size_t n = p_.size();
  std::vector<int32_t> run(n + 1, 0);  // pairs_[run[i] .. run[i+1]): those of first particle i
  for (const auto& e : pairs_) ++run[e.i + 1];
  for (std::size_t i = 0; i < n; ++i) run[i + 1] += run[i];
  auto at = [&](int32_t i) { return now.empty() ? i : now[i]; };
  std::ostringstream bad;
  for (const OpenContact& c : open_pp) {
    const int32_t a = std::min(at(c.i), at(c.b)), b = std::max(at(c.i), at(c.b));
    const auto first = pairs_.begin() + run[a], last = pairs_.begin() + run[a + 1];
    const auto it = std::lower_bound(first, last, b, [](const PairEntry& e, int32_t j) { return e.j < j; });
    if (it != last && it->j == b) {
      pair_open_[std::size_t(it - pairs_.begin())] = 1;
      it->s = c.s;
      continue;
    }
    // missing: legitimate only for two bodies that separated in the drift just before the
    // rebuild (the force pass would close the contact at once); see load_history
    const Vec3 d{p_.px[b] - p_.px[a], p_.py[b] - p_.py[a], p_.pz[b] - p_.pz[a]};
    if (norm(d) < p_.rad[a] + p_.rad[b]) bad << " particles " << p_.id[a] << "-" << p_.id[b];
  }
  std::vector<std::size_t> wrun(walls_.size() + 1, 0);  // wpairs_ of wall w: [wrun[w], wrun[w+1])
  for (const auto& e : wpairs_) ++wrun[std::size_t(e.w) + 1];
  for (std::size_t w = 0; w < walls_.size(); ++w) wrun[w + 1] += wrun[w];
  for (const OpenContact& c : open_pw) {
    const int32_t i = at(c.i), w = c.b;
    const auto first = wpairs_.begin() + wrun[w], last = wpairs_.begin() + wrun[w + 1];
    const auto it = std::lower_bound(first, last, i, [](const WallEntry& e, int32_t q) { return e.i < q; });
    if (it != last && it->i == i) {
      it->active = true;
      it->s = c.s;
      continue;
    }
    if (walls_[w].distance({p_.px[i], p_.py[i], p_.pz[i]}, nullptr) < p_.rad[i])
      bad << " particle " << p_.id[i] << "-wall " << w;
  }
  if (!bad.str().empty())
    throw SimulationError("internal error at step " + std::to_string(step_) +
                          ": open contact(s) missing from the pair lists (" + bad.str() + ")");
  hist_inline_ = true;
}

}  // namespace powderstream::dem
