// SPDX-License-Identifier: GPL-3.0-or-later
// Particle storage (see particles.hpp): insertion, removal by swap, reservation, renumbering.
#include "dem/particles.hpp"

namespace powderstream::dem {

void Particles::push(int64_t pid, Vec3 x, Vec3 v, Vec3 w, double r, double m, int material,
                     int32_t s) {
  px.push_back(x.x); py.push_back(x.y); pz.push_back(x.z);
  vx.push_back(v.x); vy.push_back(v.y); vz.push_back(v.z);
  wx.push_back(w.x); wy.push_back(w.y); wz.push_back(w.z);
  ax.push_back(0); ay.push_back(0); az.push_back(0);
  bx.push_back(0); by.push_back(0); bz.push_back(0);
  ex.push_back(0); ey.push_back(0); ez.push_back(0);
  rad.push_back(r); mass.push_back(m); invm.push_back(1.0 / m);
  invI.push_back(1.0 / (0.4 * m * r * r));  // solid sphere I = 2/5 m r^2
  mat.push_back(material); ncoll.push_back(0); nwall.push_back(0); slot.push_back(s);
  id.push_back(pid);
}

void Particles::reserve(std::size_t n) {
  for (auto* v : {&px, &py, &pz, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &bx, &by, &bz,
                  &ex, &ey, &ez, &rad, &mass, &invm, &invI})
    v->reserve(n);
  for (auto* v : {&mat, &ncoll, &nwall, &slot}) v->reserve(n);
  id.reserve(n);
}

void Particles::swap_remove(std::size_t i) {
  const std::size_t last = id.size() - 1;
  auto mv = [&](auto& v) {
    v[i] = v[last];
    v.pop_back();
  };
  for (auto* v : {&px, &py, &pz, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &bx, &by, &bz,
                  &ex, &ey, &ez, &rad, &mass, &invm, &invI})
    mv(*v);
  for (auto* v : {&mat, &ncoll, &nwall, &slot}) mv(*v);
  mv(id);
}

void Particles::permute(const std::vector<int32_t>& order) {
  auto apply = [&](auto& v) {
    auto old = v;
    for (std::size_t k = 0; k < order.size(); ++k) v[k] = old[order[k]];
  };
  for (auto* v : {&px, &py, &pz, &vx, &vy, &vz, &wx, &wy, &wz, &ax, &ay, &az, &bx, &by, &bz,
                  &ex, &ey, &ez, &rad, &mass, &invm, &invI})
    apply(*v);
  for (auto* v : {&mat, &ncoll, &nwall, &slot}) apply(*v);
  apply(id);
}

}  // namespace powderstream::dem
