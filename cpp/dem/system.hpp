// SPDX-License-Identifier: GPL-3.0-or-later
// The DEM system of the powder: spheres, walls, contact laws, time stepping, recorders.
//
// Storage: structure of arrays (Particles), capacity grown geometrically on insertion, no
// allocation in a time step; removal swaps the last particle into the hole and keeps the
// stable `id`. Contact history (the tangential spring) is held inline in the pair lists
// while they stand; the hash maps keyed by the ordered pair of ids (which survive
// re-ordering) are written only when something needs them: the multi-rate look-ahead, a
// removal, a checkpoint, the stored-energy diagnostics (System::sync_history). A Verlet
// rebuild carries the history from the old list to the new one by particle index.
//
// Time: an integer step counter times the contact step h (exact, reproducible). Time is cut
// into intervals of `nflight` steps (the flight step H = nflight h); removal happens at these
// aligned boundaries (and at the end of an advance), in both stepping modes. Insertion is
// exact to the contact step: a particle scheduled at time t enters at the first step s with
// s h >= t, moved there by < h of exact free flight; the global mode cuts its intervals at
// every insertion step, the multi-rate mode only where the look-ahead finds that the new
// particle could touch something before the interval ends (otherwise it is placed at the
// interval end by its exact free flight: the same state to round-off, see
// System::pending_cut). So both runs see the same events (DESIGN section 3).
//
// Two stepping modes share the force kernels:
//  * global: every particle takes every small step h (velocity Verlet); contacts from a
//    Verlet list (cut-off r_i + r_j + skin) rebuilt when the accumulated maximum
//    displacement exceeds skin/2 (the standard LAMMPS/YADE criterion);
//  * multi-rate: at each interval start a look-ahead finds every pair that could touch
//    within H (bounded approach speed, see System::build_groups); those particles and the
//    components they form advance with h over H; all others take one exact free-flight step
//    x += v H + a H^2/2, v += a H (velocity Verlet is exact for constant acceleration, so
//    both modes agree to round-off in free flight). An interval is shortened where the groups
//    would percolate through a dense stream (interval_multirate) or cut at the entry step of a
//    new particle that could touch something (pending_cut).
//
// One job per file: set-up and diagnostics (system.cpp), particle storage (particles.*), walls
// (walls.*), the broad phases (broad_phase.*), the contact law kernels (contact_laws.*) and
// the force pass (forces.cpp), pair lists and contact history (pair_lists.cpp), insertion and
// removal (insertion.cpp), the plane-crossing recorder (plane_crossings.*), the global
// stepping and the velocity-Verlet kernels (stepping.cpp), the multi-rate look-ahead
// (lookahead.cpp) and scheduler (multirate.cpp), checkpoint serialisation (checkpoint.cpp).
#pragma once
#include <omp.h>

#include <cstdint>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "common/spin_barrier.hpp"
#include "dem/broad_phase.hpp"
#include "dem/contact_laws.hpp"
#include "dem/events.hpp"
#include "dem/particles.hpp"
#include "dem/vec3.hpp"
#include "dem/walls.hpp"

namespace powderstream::dem {

// An unstable or inconsistent run; the Python layer turns it into SimulationError.
class SimulationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The full dynamic state of a System as named flat arrays (checkpoints, DESIGN section 2):
// everything that determines the future besides the set-up (materials, walls, box, planes,
// which the restoring side rebuilds from the same case and which are checked by count).
// Doubles are copied bit for bit, so a restored system continues bit-identically.
struct StateArrays {
  std::map<std::string, std::vector<double>> f64;
  std::map<std::string, std::vector<int64_t>> i64;
  std::map<std::string, std::vector<int32_t>> i32;
};

struct Stats {
  int64_t steps = 0;          // small steps advanced (time / h)
  int64_t intervals = 0;      // flight intervals
  int64_t small_updates = 0;  // particle updates with the small step h
  int64_t free_updates = 0;   // particle free-flight updates with the flight step H
  int64_t rebuilds = 0;       // Verlet-list rebuilds (global mode)
  int64_t group_iterations = 0;  // look-ahead fixed-point iterations (multi-rate)
  int64_t inserted = 0;
  int64_t removed = 0;
  int64_t contacts_pp = 0;  // particle-particle contact events
  int64_t contacts_pw = 0;  // particle-wall contact events
  int64_t insertion_wall_fixes = 0;  // insertions moved out of an interpolated wall overlap
  int64_t insertion_particle_fixes = 0;  // insertions moved out of an overlap with a particle
  int64_t insertion_cuts = 0;  // multi-rate intervals cut at the entry step of a new particle
  int64_t group_members = 0;   // multi-rate: group members summed over the intervals
  int64_t shortened = 0;       // multi-rate intervals shortened because the groups percolated
};

class System {
 public:
  System(LawKind law, Vec3 gravity, double shear_ratio);

  // --- set-up -------------------------------------------------------------------------
  int add_material(const Material& m);  // particle or wall material (rigid: youngs = inf)
  int add_plane(Vec3 point, Vec3 normal, int material, bool absorbing, const std::string& name);
  int add_sdf(Vec3 origin, Vec3 spacing, int nx, int ny, int nz, std::vector<double> values,
              int material, bool absorbing, const std::string& name);
  void set_box(Vec3 lo, Vec3 hi);
  void set_planes(std::vector<double> z);
  // contact step h [s], steps per flight interval, Verlet skin [m] (global mode), the overlap
  // fraction of the smaller radius that stops the run as unstable
  void set_stepping(double h, int64_t nflight, double skin, double max_overlap);
  // Optional tighter safety factor on the energy bound of the multi-rate look-ahead.
  void set_energy_safety(double s) { energy_safety_ = s; }
  // Particle-particle contacts on (default) or off (coupling mode two_way: walls only).
  void set_particle_contacts(bool on) { pp_contacts_ = on; lists_valid_ = false; }
  bool particle_contacts() const { return pp_contacts_; }

  // --- particles ----------------------------------------------------------------------
  std::vector<int64_t> add_spheres(std::size_t n, const double* pos, const double* vel,
                                   const double* omega, const double* radius,
                                   const int32_t* material);
  // Queue insertions at absolute times t [s]; inserted at the first contact step at or after
  // t, moved there by the exact free flight under gravity (see insert_pending, pending_cut).
  void schedule(std::size_t n, const double* t, const double* pos, const double* vel,
                const double* radius, const int32_t* material);
  void set_external_force(std::size_t n, const double* f);

  // --- stepping -------------------------------------------------------------------------
  void advance_steps(int64_t nsteps, bool multirate);

  // --- state ----------------------------------------------------------------------------
  const Particles& particles() const { return p_; }
  Particles& particles_mut() { return p_; }
  double time() const { return double(step_) * h_; }
  int64_t step() const { return step_; }
  double h() const { return h_; }
  int64_t nflight() const { return nflight_; }
  const Stats& stats() const { return stats_; }
  const std::vector<Wall>& walls() const { return walls_; }
  const std::vector<Material>& materials() const { return mats_; }
  LawKind law() const { return law_; }
  std::size_t pending() const { return pend_.size() - pend_next_; }
  double next_pending_time() const;
  int64_t injected() const { return injected_; }
  const std::vector<int64_t>& removed_per_boundary() const { return removed_by_; }
  // take the particles `ids` out (those in flight), recorded as removed through `boundary`
  void remove_ids(const std::vector<int64_t>& ids, int32_t boundary);

  std::vector<CollisionEvent> collisions;
  std::vector<WallEvent> wall_events;
  std::vector<Crossing> crossings;
  std::vector<Removal> removals;

  // Checkpoint: export / import the full dynamic state (see StateArrays and checkpoint.cpp).
  StateArrays export_state() const;
  void import_state(const StateArrays& s);

  // Kinetic energy (translation + rotation) [J] and linear momentum [kg m/s], for tests.
  double kinetic_energy() const;
  Vec3 momentum() const;
  // Elastic energy stored in the active contacts [J].
  double contact_energy() const;
  std::size_t active_contacts() const {
    sync_history();
    return pp_hist_.size() + pw_hist_.size();
  }

 private:
  // The free-flight benchmark (benchmarks/dem, built on request) times free_flight() alone.
  friend struct FreeFlightBenchmark;

  struct PairEntry {  // (32 bytes: two to a cache line; whether the contact is open: pair_open_)
    int32_t i, j;
    Spring s;
  };
  struct WallEntry {
    int32_t i, w;
    bool active;
    Spring s;
  };

  template <LawKind L>
  void advance_impl(int64_t nsteps, bool multirate);
  template <LawKind L>
  void interval_global(int64_t n);
  template <LawKind L>
  int64_t interval_multirate(int64_t n);
  int64_t pending_cut(int64_t n);
  int64_t wake_step(double t) const;
  int64_t next_wake() const;
  bool wall_reach(const Wall& W, Vec3 x0, Vec3 v, Vec3 a, double dev, double r, double T) const;
  template <LawKind L>
  bool build_groups(int64_t n, std::size_t limit);
  // One thread's part of a force pass run by a team (interval_global's team steps): its
  // index, the team size, the team's barrier and the first pair / wall entry over the overlap
  // limit that each thread found (kNone: none).
  struct TeamPass {
    int thread, threads;
    SpinBarrier* barrier;
    int64_t* bad_pp;
    int64_t* bad_pw;
  };
  static constexpr int64_t kNone = std::numeric_limits<int64_t>::max();
  template <LawKind L>
  void compute_forces(int64_t step_index, const TeamPass* team = nullptr);
  // the threads of the force pass: several above 4096 listed contacts
  int force_threads() const {
    return pairs_.size() + wpairs_.size() > 4096 ? omp_get_max_threads() : 1;
  }
  void forces_prepare(int nt);
  // counted: true when the particles' collision counters were already counted (count_collisions,
  // by each thread of a team on its own particles); the wall counters are always counted here
  void forces_finish(int64_t step_index, int nt, int64_t bad_pp, int64_t bad_pw,
                     bool counted = false);
  void count_collisions(int nt, int32_t i0, int32_t i1);
  // the threads of the kicks and drifts: several above 8192 particles
  int particle_threads() const { return p_.size() > 8192 ? omp_get_max_threads() : 1; }
  template <LawKind L>
  int64_t team_steps(int64_t s0, int64_t n, bool& whole, bool& drifted);
  template <LawKind L>
  double stored_energy_pair(int32_t i, int32_t j, const Spring& s) const;
  template <LawKind L>
  double stored_energy_wall(int32_t i, int32_t w, const Spring& s) const;

  void rebuild_verlet();
  struct OpenContact {
    int32_t i, b;  // a particle and its partner: a particle or a wall
    Spring s;
  };
  void carry_history(const std::vector<OpenContact>& open_pp,
                     const std::vector<OpenContact>& open_pw, const std::vector<int32_t>& now);
  void load_history();
  // Write the inline history of the pair lists to the id-keyed maps (when they are stale).
  void sync_history() const;
  void release_history();
  void build_incidence();
  void split_pass(int nt);
  void kick_spin_members();
  void kick_spin_range(std::size_t m0, std::size_t m1, bool twice = false);  // members_[m0, m1)
  void kick_drift_all_spin_members(int64_t step_index);
  double kick_drift_range(std::size_t i0, std::size_t i1, int64_t step_index,
                          std::vector<Crossing>& buf);
  void kick_range(std::size_t i0, std::size_t i1);
  double kick_kick_drift_range(std::size_t i0, std::size_t i1);
  void kick_drift_members(int64_t step_index);
  void kick_members_and_all(bool all);
  void free_flight(int64_t n);
  int64_t safe_jump(int64_t remaining) const;
  void free_flight_members(int64_t k, int64_t step_index);
  void insert_pending();
  void remove_escaped();
  void forget(std::vector<int64_t>& gone);  // drop the contact histories of removed ids
  void check_finite() const;
  void update_pair_tables();
  void refresh_members();
  void merge_thread_crossings();
  void record_crossings(std::vector<Crossing>& out, int32_t i, int32_t s_old, int32_t s_new,
                        Vec3 x0, Vec3 v0, Vec3 a0, double t0, double dt) const;
  int32_t slot_of(double z, bool strict) const;
  [[noreturn]] void unstable(int64_t step_index, int64_t pid, const std::string& what) const;

  // The global mode renumbers the particles in cell order at each Verlet rebuild from this many
  // particles on (rebuild_verlet); below it the order of insertion stays.
  static constexpr std::size_t kSortMin = 8192;

  static uint64_t pp_key(int64_t a, int64_t b) {
    return a < b ? (uint64_t(a) << 32) | uint64_t(b) : (uint64_t(b) << 32) | uint64_t(a);
  }
  static uint64_t pw_key(int64_t a, int32_t w) { return (uint64_t(a) << 12) | uint64_t(w); }

  LawKind law_;
  Vec3 g_;
  double shear_ratio_;
  double h_ = 0.0;
  int64_t nflight_ = 1;
  double skin_ = 0.0;
  double max_overlap_ = 0.05;
  double energy_safety_ = 0.25;
  bool pp_contacts_ = true;

  std::vector<Material> mats_;
  std::vector<PairTable> table_;  // nmat x nmat
  bool tables_dirty_ = true;
  std::vector<Wall> walls_;
  bool has_box_ = false;
  Vec3 box_lo_, box_hi_;
  std::vector<double> planes_;

  Particles p_;
  int64_t next_id_ = 0;
  int64_t step_ = 0;
  int64_t injected_ = 0;
  std::vector<int64_t> removed_by_;  // 6 box faces + walls
  std::vector<Pending> pend_;
  std::size_t pend_next_ = 0;

  // contact history by id pair; a cache of the inline history while hist_inline_ (mutable:
  // the const readers - checkpoint, energies - materialise it, sync_history)
  mutable std::unordered_map<uint64_t, Spring> pp_hist_, pw_hist_;
  bool hist_inline_ = false;  // the pair lists hold the current history (load_history)
  // current pair lists and the particles they touch
  std::vector<PairEntry> pairs_;
  std::vector<uint8_t> pair_open_;  // per pair entry: its contact is open (sized by refresh_members)
  std::vector<WallEntry> wpairs_;
  std::vector<std::vector<PairEntry>> pair_parts_;  // per thread, the Verlet build's (rebuild_verlet)
  std::vector<int32_t> members_;
  std::vector<uint8_t> is_member_;
  // The force pass in two stages (forces.cpp): each listed contact writes what it adds to
  // each of its bodies into one record per side (`half_`: pair k -> 2k, 2k+1; wall entry k ->
  // 2 npairs + k), then each member sums its records in the order of the serial pass (pairs
  // in list order, then walls): inc_[inc_off_[m] .. inc_off_[m+1]) for members_[m].
  struct Half {
    double ax, ay, az, bx, by, bz;  // [m/s^2], [rad/s^2]
  };
  std::vector<Half> half_;
  std::vector<int32_t> inc_off_, inc_, midx_;
  bool inc_valid_ = false;  // inc_ matches the current lists (reset by refresh_members)
  // The split of the pass among threads (forces.cpp, split_pass): block t takes the pairs
  // [kcut_[t], kcut_[t+1]) (whole runs of one first particle), the particles
  // [icut_[t], icut_[t+1]), their members [mcut_[t], mcut_[t+1]) and their wall entries; a
  // particle that gets a contact from another block's pairs is shared (is_shared_; its records
  // are summed in stage 2, shared_: its member index, ascending). In a team step, thread t
  // then sums the shared particles among [pcut_[t], pcut_[t+1]) (shared_[scut_[t] ..
  // scut_[t+1])) and kicks and drifts those particles and their members [pmcut_[t],
  // pmcut_[t+1]).
  std::vector<std::size_t> kcut_;
  std::vector<int32_t> icut_, mcut_, shared_, pcut_, pmcut_, scut_;
  std::vector<int32_t> wsplit_, woff_;  // wall entries by block: wsplit_[woff_[t] .. woff_[t+1])
  std::vector<uint8_t> is_shared_;  // per particle
  // block t's pairs in segments segs_[seg_off_[t] .. seg_off_[t+1]) of whole runs, in list
  // order: those of a segment without shared particles add at once, as on one thread
  struct Segment {
    std::size_t k0, k1;
    bool shared;
  };
  std::vector<Segment> segs_;
  std::vector<int32_t> seg_off_;
  int split_threads_ = 0;           // the thread count of the split (0: none)
  // per block since the split: the work given to it (split_pass's units) and the wall time
  // its first stage took [s]; the next split gives each block work in proportion to its rate;
  // the same for each thread's particles in the team steps' second part
  std::vector<double> block_work_, block_time_, kick_work_, kick_time_;
  struct ThreadEvents {
    std::vector<std::pair<int64_t, CollisionEvent>> pp;  // (pair index, event)
    std::vector<std::pair<int64_t, WallEvent>> pw;
  };
  std::vector<ThreadEvents> tev_;
  bool lists_valid_ = false;  // global mode Verlet list valid for the current particle order
  double disp_ = 0.0;         // [m] accumulated max displacement since the last rebuild
  double margin_ = 0.0;       // [m] look-ahead margin of the current interval
  CellGrid grid_;
  Sweep sweep_;  // the look-ahead's
  // summary of the last look-ahead, for the test of the particles entering in its interval:
  // mean velocity and free-flight acceleration, the largest deviations from them, the
  // largest radius and deviation bound D; grid_ valid for the current particles
  Vec3 la_ub_, la_ab_;
  double la_vdev_ = 0, la_adev_ = 0, la_rmax_ = 0, la_dmax_ = 0;
  bool la_grid_ = false;
  int64_t la_len_ = 0;  // multi-rate interval length [steps] that the groups allowed last (0: H)

  // multi-rate work arrays (sized to the particle count, reused)
  std::vector<double> dev_;    // velocity-deviation bound D_i [m/s]
  std::vector<int32_t> uf_;    // union-find parent
  std::vector<double> acc_;    // per-root accumulators
  std::vector<std::vector<Crossing>> tbuf_;

  Stats stats_;
};

}  // namespace powderstream::dem
