// SPDX-License-Identifier: GPL-3.0-or-later
// Contact laws of the powder: normal (+) tangential components, chosen at compile time.
//
// A law is a value of `LawKind`; the force kernel `contact_force<L>` is a template, so one
// dispatch happens per batch of contacts (for_law) and the per-contact code is
// inlined with `if constexpr` - no virtual call per contact (STYLE habit 2, as Lethe's
// particle-particle force). Each component keeps its own history: the tangential spring
// vector `Spring::f` [N] (the normal part is history-free, it follows from the overlap).
//
// Parameters are measurable (E, nu, friction, density, restitution); stiffnesses are derived
// per contact from the two materials and radii (DESIGN section 3, MercuryDPM habit).
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include "common/blend.hpp"
#include "dem/vec3.hpp"

namespace powderstream::dem {

// The compiled contact laws, X(enumerator, case name, id): the one list that LawKind, the
// dispatch (for_law), the explicit instantiations of the force kernels and the binding's check
// of an id are generated from. The ids are the registry's (powderstream.registry.contact).
#define POWDERSTREAM_CONTACT_LAWS(X) \
  X(Linear, "linear", 0)             \
  X(HertzMindlin, "hertz_mindlin", 1)

enum class LawKind : int {
#define POWDERSTREAM_LAW_ENUM(e, name, id) e = id,
  POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_LAW_ENUM)
#undef POWDERSTREAM_LAW_ENUM
};

struct LawInfo {
  LawKind kind;
  const char* name;
};
inline constexpr LawInfo kContactLaws[] = {
#define POWDERSTREAM_LAW_INFO(e, name, id) {LawKind::e, name},
    POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_LAW_INFO)
#undef POWDERSTREAM_LAW_INFO
};

// The law of a compiled id; std::invalid_argument (Python: ValueError) naming the id and the
// known ones otherwise.
LawKind law_from_id(int id);

// Calls f(std::integral_constant<LawKind, L>{}) for the law L = law: one dispatch per batch,
// the per-contact code compiled per law (no run-time branch on the law inside).
template <class F>
decltype(auto) for_law(LawKind law, F&& f) {
  switch (law) {
#define POWDERSTREAM_LAW_CASE(e, name, id) \
  case LawKind::e:                         \
    return f(std::integral_constant<LawKind, LawKind::e>{});
    POWDERSTREAM_CONTACT_LAWS(POWDERSTREAM_LAW_CASE)
#undef POWDERSTREAM_LAW_CASE
  }
  throw std::invalid_argument("unknown contact law");
}

// A particle or wall material. A wall is "rigid" when youngs = +inf.
struct Material {
  double density = 0.0;      // [kg/m^3] (unused for walls)
  double youngs = 0.0;       // [Pa]
  double poisson = 0.0;      // [-]
  double friction = 0.0;     // [-] coefficient tan(phi)
  double restitution = 1.0;  // [-] normal restitution (hertz_mindlin only; linear is elastic)
  bool rigid() const { return std::isinf(youngs); }
};

// Constants of one material pair that do not depend on the radii (computed once per pair
// of materials, looked up per contact).
struct PairTable {
  double E1 = 0, E2 = 0;  // [Pa] the two Young's moduli (linear law: k_n from E r; inf: rigid)
  double Estar = 0;       // [Pa] 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Hertz)
  double Gstar = 0;       // [Pa] 1/G* = 2(2-nu1)(1+nu1)/E1 + 2(2-nu2)(1+nu2)/E2 (Mindlin)
  double mu = 0;          // [-] Coulomb coefficient: the smaller of the two (as YADE FrictPhys)
  double gamma = 0;       // [-] dimensionless normal damping of the Hertz law (0 = elastic)
  double restitution = 1;  // [-] the smaller of the two restitution coefficients
};

// Tangential history of one contact.
struct Spring {
  Vec3 f;  // [N] tangential (shear) force carried by the spring, in the contact plane
};

// Per-contact constants that depend on the radii and masses.
struct ContactConst {
  double kn = 0;     // [N/m] linear normal stiffness
  double ks = 0;     // [N/m] linear shear stiffness
  double Estar = 0, Gstar = 0, Rstar = 0, mstar = 0, gamma = 0;  // Hertz-Mindlin
  double mu = 0;
};

// The one dimensionless damping coefficient gamma of the Hertz law with Tsuji-type damping
//   f_n = 4/3 E* sqrt(R*) d^{3/2} + gamma sqrt(m* S_n) d',  S_n = 2 E* sqrt(R* d)
// (Tsuji, Tanaka & Ishida 1992, Powder Technol. 71:239; the sqrt(m* S_n) scaling as in
// Antypov & Elliott 2011, EPL 94:50004), with the total normal force clamped at >= 0 (no
// attraction). With this d^{1/4} scaling the coefficient of restitution does not depend on
// the impact speed, so gamma(e) is found once by integrating the dimensionless impact
// x'' = -x^{3/2} - gamma sqrt(3/2) x^{1/4} x',  x(0) = 0, x'(0) = 1,  e = -x'(t_end)
// and inverting by bisection (hertz_damping_for_restitution in contact_laws.cpp).
// We do not use the closed form beta = ln e / sqrt(ln^2 e + pi^2) with the 2 sqrt(5/6)
// factor: that expression is exact for a linear spring-dashpot only and gives a restitution
// a few percent off e for the Hertz spring (Thornton et al. 2013, Powder Technol. 233:30).
double hertz_damping_for_restitution(double e);
// The restitution the dimensionless impact gives for a damping gamma (used by the above
// and by the tests).
double hertz_restitution_for_damping(double gamma);

inline PairTable make_pair_table(const Material& a, const Material& b) {
  PairTable t;
  t.E1 = a.youngs;
  t.E2 = b.youngs;
  double ie = 0.0, ig = 0.0;
  if (!a.rigid()) {
    ie += (1.0 - a.poisson * a.poisson) / a.youngs;
    ig += 2.0 * (2.0 - a.poisson) * (1.0 + a.poisson) / a.youngs;
  }
  if (!b.rigid()) {
    ie += (1.0 - b.poisson * b.poisson) / b.youngs;
    ig += 2.0 * (2.0 - b.poisson) * (1.0 + b.poisson) / b.youngs;
  }
  t.Estar = 1.0 / ie;
  t.Gstar = 1.0 / ig;
  t.mu = std::min(a.friction, b.friction);
  t.restitution = std::min(a.restitution, b.restitution);
  t.gamma = t.restitution < 1.0 ? hertz_damping_for_restitution(t.restitution) : 0.0;
  return t;
}

// Constants of a particle-particle contact (radii r1, r2 [m], masses m1, m2 [kg]).
// Linear (YADE Ip2_FrictMat_FrictMat_FrictPhys): k_n = 2 E1 r1 E2 r2 / (E1 r1 + E2 r2),
// k_s = ratio k_n.
template <LawKind L>
inline __attribute__((always_inline)) ContactConst pair_const(const PairTable& t, double r1,
                                                              double r2, double m1, double m2,
                                                              double shear_ratio) {
  // (built as one aggregate, not field by field: GCC then keeps it in registers in the
  // vectorised pair pass)
  if constexpr (L == LawKind::Linear) {
    const double a = t.E1 * r1, b = t.E2 * r2;
    const double kn = 2.0 * a * b / (a + b);
    return ContactConst{kn, shear_ratio * kn, 0.0, 0.0, 0.0, 0.0, 0.0, t.mu};
  } else {
    return ContactConst{0.0, 0.0, t.Estar, t.Gstar, r1 * r2 / (r1 + r2), m1 * m2 / (m1 + m2),
                        t.gamma, t.mu};
  }
}

// Constants of a particle-wall contact (the wall has infinite mass).
// Linear, as YADE: its sphere-wall geometry (Ig2_Wall_Sphere_ScGeom) gives both sides the
// sphere's radius, so FrictPhys's k_n = 2 E1 r E2 r/(E1 r + E2 r) - E r for a wall of the
// particle's material; a rigid wall (E2 = inf) is the limit 2 E1 r. Hertz: R* = r1, m* = m1.
template <LawKind L>
inline ContactConst wall_const(const PairTable& t, double r1, double m1, double shear_ratio) {
  ContactConst c;
  c.mu = t.mu;
  if constexpr (L == LawKind::Linear) {
    if (std::isinf(t.E1) || std::isinf(t.E2)) {
      c.kn = 2.0 * std::min(t.E1, t.E2) * r1;
    } else {
      const double a = t.E1 * r1, b = t.E2 * r1;
      c.kn = 2.0 * a * b / (a + b);
    }
    c.ks = shear_ratio * c.kn;
  } else {
    c.Estar = t.Estar;
    c.Gstar = t.Gstar;
    c.Rstar = r1;
    c.mstar = m1;
    c.gamma = t.gamma;
  }
  return c;
}

// Force on body 1 of a contact and the update of its tangential spring over one step h.
//   n      unit normal from body 1 towards body 2
//   delta  overlap [m] (> 0)
//   vrel   velocity of body 1 relative to body 2 at the contact point [m/s]
//   twist  rotation angle of the contact frame about n during the step [rad]
// Returns the force on body 1 [N]; `ft` (the tangential part, for the torques) and `fn`
// (the normal force magnitude) are returned through the references.
//
// Tangential spring (Cundall & Strack 1979; YADE ScGeom::rotate + Law2_ScGeom_FrictPhys_
// CundallStrack semantics): the stored spring is first carried with the contact - projected
// into the new contact plane with its magnitude kept, then turned by the twist about n -
// then incremented by -k_t v_t h and capped at mu f_n (Coulomb sliding).
// Written with selects (blend) instead of branches, so that the batched pair pass (forces.cpp)
// vectorises; a select takes one of two computed values, so the results are those of the
// branches bit for bit (an unselected quotient may be 0/0 and is never used).
template <LawKind L>
inline __attribute__((always_inline)) Vec3 contact_force(const ContactConst& c, double delta,
                                                         Vec3 n, Vec3 vrel, double twist,
                                                         double h, Spring& s, Vec3& ft,
                                                         double& fn) {
  const double vn = dot(vrel, n);  // [m/s] approach speed (> 0 when closing)
  const Vec3 vt = vrel - vn * n;   // [m/s] sliding velocity in the contact plane
  // Carry the old spring with the contact frame (a spring of zero stays zero).
  const Vec3 f_old = s.f;
  const double f0 = norm2(f_old);
  Vec3 fp = f_old - dot(f_old, n) * n;
  const double f1 = norm2(fp);
  fp = select(f1 > 0.0, std::sqrt(f0 / f1) * fp, fp);  // magnitude kept
  fp += twist * cross(n, fp);
  Vec3 f = select(f0 > 0.0, fp, f_old);
  double kt;
  if constexpr (L == LawKind::Linear) {
    fn = c.kn * delta;
    kt = c.ks;
  } else {
    const double sq = std::sqrt(c.Rstar * delta);  // [m]
    const double fh = (4.0 / 3.0) * c.Estar * sq * delta;  // Hertz (1882)
    const double Sn = 2.0 * c.Estar * sq;  // [N/m] tangent normal stiffness
    const double fd = fh + c.gamma * std::sqrt(c.mstar * Sn) * vn;
    // no attraction (included in the gamma(e) calibration)
    fn = blend(c.gamma > 0.0, blend(fd < 0.0, 0.0, fd), fh);
    kt = 8.0 * c.Gstar * sq;  // Mindlin (1949) no-slip tangential stiffness [N/m]
  }
  f -= (kt * h) * vt;
  const double cap = c.mu * fn;  // [N] Coulomb limit
  const double fm2 = norm2(f);
  const double slide = blend(fm2 > 0.0, cap / std::sqrt(fm2), 0.0);
  f = select(fm2 > cap * cap, slide * f, f);
  s.f = f;
  ft = f;
  return f - fn * n;
}

// Elastic energy stored in a contact [J] (used only to bound speeds for the multi-rate
// look-ahead): normal spring + tangential spring.
template <LawKind L>
inline double stored_energy(const ContactConst& c, double delta, const Spring& s) {
  if (delta <= 0.0) return 0.0;
  if constexpr (L == LawKind::Linear) {
    double e = 0.5 * c.kn * delta * delta;
    if (c.ks > 0.0) e += 0.5 * norm2(s.f) / c.ks;
    return e;
  } else {
    const double sq = std::sqrt(c.Rstar * delta);
    double e = (8.0 / 15.0) * c.Estar * sq * delta * delta;  // int_0^d 4/3 E* sqrt(R*) x^1.5 dx
    const double kt = 8.0 * c.Gstar * sq;
    if (kt > 0.0) e += 0.5 * norm2(s.f) / kt;
    return e;
  }
}

}  // namespace powderstream::dem
