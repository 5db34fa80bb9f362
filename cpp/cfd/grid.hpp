// SPDX-License-Identifier: GPL-3.0-or-later
// Graded Cartesian grid and the staggered (MAC) data layout of the gas solver.
//
// This header is the layout contract between the CFD layer and the coupling layer
// (docs/developer/contract.md, section "CFD data layout"). Summary:
//
//  * Cells (i, j, k), 0 <= i < nx, 0 <= j < ny, 0 <= k < nz. Per axis the grid is given by
//    its face coordinates xf[0..nx] [m] (strictly increasing; uniform or graded); the cell
//    centre is the midpoint xc[i] = (xf[i] + xf[i+1]) / 2 and the width dx[i] = xf[i+1] - xf[i].
//  * Staggered MAC placement (Harlow & Welch 1965):
//      p, solid mask, body force f   at cell centres (xc[i], yc[j], zc[k])
//      u (x-velocity)                on x-faces       (xf[i], yc[j], zc[k]),  0 <= i <= nx
//      v (y-velocity)                on y-faces       (xc[i], yf[j], zc[k]),  0 <= j <= ny
//      w (z-velocity)                on z-faces       (xc[i], yc[j], zf[k]),  0 <= k <= nz
//    so u[i] is the WEST face of cell i, v[j] the SOUTH face, w[k] the BOTTOM face.
//  * Storage: every field (p, u, v, w and the solver's work arrays) is ONE padded array of
//    (nx+2) * (ny+2) * (nz+2) doubles with one ghost layer on each side, x fastest:
//        index(i, j, k) = (i + 1) + (nx + 2) * ((j + 1) + (ny + 2) * (k + 1)),  -1 <= i <= nx.
//    The same index addresses the cell (i,j,k) in p and its west/south/bottom faces in u/v/w,
//    so a stencil moves by +-1 (x), +-sy = nx+2 (y), +-sz = (nx+2)(ny+2) (z) in every array.
//    The face i = nx (east boundary face) sits in the ghost slot of the padded x range; the
//    slots i = -1 (and j = -1, ny, k = -1, nz for the tangential directions) are ghosts that the
//    solver fills from the boundary conditions before each operator evaluation (mirror for
//    no-slip walls, copy for zero-gradient free boundaries, the opposite side for periodic axes).
//  * Python sees numpy views without ghosts (strided views of the padded arrays):
//        p (nz, ny, nx)   u (nz, ny, nx+1)   v (nz, ny+1, nx)   w (nz+1, ny, nx)
//    indexed [k, j, i] (C order, x fastest), so u[k, j, i] is the x-velocity at (xf[i], yc[j], zc[k]).
//  * Body force f [m/s^2] (the coupling's reaction -F/(V_c rho_f), plus gravity if wanted) is
//    CELL-CENTRED, a separate contiguous array (nz, ny, nx, 3) (component last). The momentum
//    equation of a face uses the volume-weighted average of the two cells it separates,
//    f_face = (f_L dx_L + f_R dx_R) / (dx_L + dx_R), which is the integral of the cell-wise
//    constant field over the face's control volume (half of each neighbouring cell).
//  * Periodic axis: face n duplicates face 0 (the solver keeps them equal); the ghosts hold the
//    values from the opposite side.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace powderstream::cfd {

// Boundary kind of one side of the box (x-, x+, y-, y+, z-, z+).
enum class Side : int {
  wall = 0,      // no-slip, velocity given (wall_velocity; 0 = fixed wall, lid of a cavity),
                 // zero normal pressure gradient
  free = 1,      // zero-gradient velocity, total pressure p0 (outflow) / p0 - |u|^2/2 (inflow)
  periodic = 2,  // both sides of the axis must be periodic
};

// One axis of a graded Cartesian grid.
struct Axis {
  std::vector<double> faces;   // [m] n+1 strictly increasing face coordinates
  std::vector<double> width;   // [m] n+2 cell widths including the two ghost cells
  std::vector<double> centre;  // [m] n+2 cell centres including the two ghost cells
  // [m] n+1 distances between the centres of the cells on either side of face f
  // (f = 0..n; at a boundary face the ghost cell mirrors the first cell, or wraps if periodic).
  std::vector<double> cdist;
  int n = 0;
  bool periodic = false;

  Axis() = default;
  Axis(std::vector<double> f, bool per) : faces(std::move(f)), periodic(per) {
    n = static_cast<int>(faces.size()) - 1;
    if (n < 1) throw std::invalid_argument("axis needs at least one cell");
    width.assign(n + 2, 0.0);
    centre.assign(n + 2, 0.0);
    for (int i = 0; i < n; ++i) {
      width[i + 1] = faces[i + 1] - faces[i];
      if (!(width[i + 1] > 0.0)) throw std::invalid_argument("face coordinates must increase");
      centre[i + 1] = 0.5 * (faces[i] + faces[i + 1]);
    }
    // Ghost cells: mirror image of the first/last cell (walls, free boundaries) or the cell of
    // the opposite side (periodic), placed beyond the boundary face.
    width[0] = periodic ? width[n] : width[1];
    width[n + 1] = periodic ? width[1] : width[n];
    centre[0] = faces[0] - 0.5 * width[0];
    centre[n + 1] = faces[n] + 0.5 * width[n + 1];
    cdist.assign(n + 1, 0.0);
    for (int f = 0; f <= n; ++f) cdist[f] = centre[f + 1] - centre[f];
  }
  // Width of cell i (-1 <= i <= n) [m].
  double dx(int i) const { return width[i + 1]; }
  // Centre of cell i (-1 <= i <= n) [m].
  double xc(int i) const { return centre[i + 1]; }
  double length() const { return faces[n] - faces[0]; }
};

// The grid: three axes and the padded index arithmetic shared by every field.
struct Grid {
  Axis ax, ay, az;
  int nx = 0, ny = 0, nz = 0;
  std::ptrdiff_t sy = 0, sz = 0;  // index strides of y and z in the padded arrays
  std::size_t size = 0;           // padded array length (nx+2)(ny+2)(nz+2)

  Grid() = default;
  Grid(Axis x, Axis y, Axis z) : ax(std::move(x)), ay(std::move(y)), az(std::move(z)) {
    nx = ax.n;
    ny = ay.n;
    nz = az.n;
    sy = nx + 2;
    sz = static_cast<std::ptrdiff_t>(nx + 2) * (ny + 2);
    size = static_cast<std::size_t>(sz) * (nz + 2);
  }
  // Padded index of cell (i, j, k) and of its west/south/bottom faces; -1 <= i <= nx etc.
  std::ptrdiff_t index(int i, int j, int k) const {
    return (i + 1) + sy * (j + 1) + sz * (k + 1);
  }
  std::size_t cells() const { return static_cast<std::size_t>(nx) * ny * nz; }
};

}  // namespace powderstream::cfd
