// SPDX-License-Identifier: GPL-3.0-or-later
// The compiled law list's id check, and the calibration of the Hertz normal damping to a
// coefficient of restitution.
#include "dem/contact_laws.hpp"

#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

namespace powderstream::dem {

LawKind law_from_id(int id) {
  std::string known;
  for (const LawInfo& l : kContactLaws) {
    if (int(l.kind) == id) return l.kind;
    known += (known.empty() ? "" : ", ") + std::string(l.name) + " = " + std::to_string(int(l.kind));
  }
  throw std::invalid_argument("unknown contact law id " + std::to_string(id) +
                              "; the compiled laws are " + known);
}

namespace {
// Right-hand side of the dimensionless damped Hertz impact (see contact_laws.hpp):
// x'' = max(0, x^{3/2} + g x^{1/4} x') * (-1), with g = gamma sqrt(3/2).
inline double accel(double x, double v, double g) {
  if (x <= 0.0) return 0.0;
  const double f = x * std::sqrt(x) + g * std::sqrt(std::sqrt(x)) * v;
  return f > 0.0 ? -f : 0.0;
}
}  // namespace

double hertz_restitution_for_damping(double gamma) {
  // Classical RK4 on (x, v) from x = 0, v = 1 until x returns to 0. The dimensionless
  // contact lasts 2.94 (elastic: 2 * 1.4716...), so dt = 2e-5 gives ~1.5e5 steps; the end
  // point is found by linear interpolation of the last step. Accuracy ~1e-9 in e, far below
  // the 1 % of the tests.
  const double g = gamma * std::sqrt(1.5);
  const double dt = 2e-5;
  double x = 0.0, v = 1.0;
  for (int it = 0; it < 10000000; ++it) {
    const double k1x = v, k1v = accel(x, v, g);
    const double k2x = v + 0.5 * dt * k1v, k2v = accel(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, g);
    const double k3x = v + 0.5 * dt * k2v, k3v = accel(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, g);
    const double k4x = v + dt * k3v, k4v = accel(x + dt * k3x, v + dt * k3v, g);
    const double xn = x + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
    const double vn = v + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (it > 0 && xn <= 0.0) {
      // Separation inside this step: interpolate the velocity at x = 0.
      const double s = x / (x - xn);
      return -(v + s * (vn - v));
    }
    x = xn;
    v = vn;
  }
  throw std::runtime_error("hertz_restitution_for_damping: impact did not end");
}

namespace {
double calibrate_damping(double e);  // the root finding below
}  // namespace

double hertz_damping_for_restitution(double e) {
  if (!(e > 0.0 && e <= 1.0))
    throw std::invalid_argument("restitution must be in (0, 1]");
  if (e == 1.0) return 0.0;
  // A pure function of e that costs ~10 integrated impacts (~0.1 s): computed once per value
  // per process (every material pair of every system asks for it; the walls' pairs share e)
  static std::mutex lock;
  static std::map<double, double> known;
  std::lock_guard<std::mutex> guard(lock);
  const auto it = known.find(e);
  if (it != known.end()) return it->second;
  const double g = calibrate_damping(e);
  known.emplace(e, g);
  return g;
}

namespace {
double calibrate_damping(double e) {
  // e(gamma) decreases monotonically from 1 at gamma = 0: bracket, then the Illinois
  // (modified regula falsi) iteration on f(gamma) = e(gamma) - e, which keeps the bracket
  // and converges superlinearly (~8 impact integrations instead of ~40 for bisection).
  double lo = 0.0, hi = 1.0;
  double flo = 1.0 - e, fhi = hertz_restitution_for_damping(hi) - e;
  while (fhi > 0.0) {
    lo = hi; flo = fhi;
    hi *= 2.0;
    if (hi > 1e3) throw std::invalid_argument("restitution too small to calibrate");
    fhi = hertz_restitution_for_damping(hi) - e;
  }
  int side = 0;
  double x = hi;
  for (int it = 0; it < 100; ++it) {
    x = (lo * fhi - hi * flo) / (fhi - flo);
    const double fx = hertz_restitution_for_damping(x) - e;
    if (std::abs(fx) < 1e-12 || hi - lo < 1e-13 * hi) break;
    if (fx > 0.0) {  // root above x
      lo = x; flo = fx;
      if (side == -1) fhi *= 0.5;
      side = -1;
    } else {
      hi = x; fhi = fx;
      if (side == +1) flo *= 0.5;
      side = +1;
    }
  }
  return x;
}
}  // namespace

}  // namespace powderstream::dem
