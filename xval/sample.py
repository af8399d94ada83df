"""Sample preparation: polydisperse disks on a grid between two rough walls.

The one generator every engine uses, so "identical scene" means identical bytes.

Conventions (recorded in the trajectory's ``/sample`` attributes):

* x periodic in [0, L), L = n_w l_w exactly; y upwards.
* Bottom wall: first row centres at (i l_w, 0), i = 0..n_w-1. A second row
  (``walls.rows = 2``) sits behind it, at (i l_w + l_w/2, -d_w).
* Top wall: a rigid copy offset by +l_w/2 in x, first row at y = H (the loose
  box height), second row at (i l_w, H + d_w).
* Placement grid: pitch p = 1.05 d_max. Columns n_col = floor(L / p), column
  pitch p_x = L / n_col >= p; rows from y_0 = d_w/2 + p/2 up, pitch p, while
  a row's top (y + p/2) stays below H - d_w/2. Capacity = n_col n_row. Sites
  are filled bottom row first; the sites of the last (partial) row and the
  assignment of diameters to sites are random. Each disk is jittered inside its
  cell by at most 0.49 (p - d_max) in x and y, so no two disks can overlap and
  no disk touches a wall disk.
* Diameters uniform by area: d(u) = d_max d_min / (d_max + u (d_min - d_max)),
  u ~ U(0, 1) (docs/spec/method.md §1).

The random stream is numpy's PCG64 seeded with ``scene.seed``; the operations
are IEEE float64 arithmetic only, so the same seed gives the same bytes on any
machine.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .units import minimum_image

GRID_PITCH_FACTOR = 1.05
JITTER_FRACTION = 0.49


@dataclass(frozen=True)
class Sample:
    """A generated sample (all arrays float64, SI).

    Attributes:
        position ((N, 2) float64): grain centres [m].
        radius ((N,) float64): grain radii [m].
        bottom_wall ((n_b, 2) float64): bottom wall-disk centres [m].
        top_wall ((n_t, 2) float64): top wall-disk centres, at the loose height [m].
        wall_radius (float): wall-disk radius d_w / 2 [m].
        length (float): periodic length L [m].
        height (float): initial distance between the first rows' centre lines [m].
    """
    position: np.ndarray
    radius: np.ndarray
    bottom_wall: np.ndarray
    top_wall: np.ndarray
    wall_radius: float
    length: float
    height: float

    @property
    def n(self) -> int:
        return len(self.radius)

    def overlaps(self) -> int:
        """Count overlapping grain-grain and grain-wall pairs (brute force; tests)."""
        x, r, L = self.position, self.radius, self.length
        walls = np.vstack([self.bottom_wall, self.top_wall])
        allx = np.vstack([x, walls])
        allr = np.concatenate([r, np.full(len(walls), self.wall_radius)])
        count = 0
        for i in range(len(x)):
            dx = allx[i + 1:] - x[i]
            dx[:, 0] = minimum_image(dx[:, 0], L)
            dist = np.hypot(dx[:, 0], dx[:, 1])
            count += int(np.sum(dist < r[i] + allr[i + 1:]))
        return count


def diameters(n: int, d_min: float, d_max: float, rng: np.random.Generator) -> np.ndarray:
    """Diameters uniform by area (docs/spec/method.md §1)."""
    u = rng.random(n)
    return d_max * d_min / (d_max + u * (d_min - d_max))


def number_cdf(d, d_min: float, d_max: float):
    """Number CDF of the law: P(D <= d) = (1/d_min - 1/d) / (1/d_min - 1/d_max).

    1/D is uniform, so the number density is proportional to 1/d^2 and the
    area-weighted density (d^2 times it) is uniform: "uniform by area".
    """
    return (1.0 / d_min - 1.0 / np.asarray(d)) / (1.0 / d_min - 1.0 / d_max)


def area_cdf(d, d_min: float, d_max: float):
    """Area-weighted CDF of the law: the area fraction in disks <= d, (d - d_min)/(d_max - d_min)."""
    return (np.asarray(d) - d_min) / (d_max - d_min)


def _grid(scene) -> tuple[float, float, int, int, float]:
    p = GRID_PITCH_FACTOR * scene.particles.d_max
    L = scene.length
    H = scene.height0
    rw = 0.5 * scene.d_wall
    ncol = int(math.floor(L / p))
    y0 = rw + 0.5 * p
    nrow = int(math.floor((H - rw - 0.5 * p - y0) / p)) + 1 if H - rw - 0.5 * p >= y0 else 0
    return p, L / max(ncol, 1), ncol, max(nrow, 0), y0


def grid_capacity(scene) -> tuple[int, int, int]:
    """(capacity, n_col, n_row) of the placement grid in the loose box."""
    _, _, ncol, nrow, _ = _grid(scene)
    return ncol * nrow, ncol, nrow


def wall_rows(scene, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Bottom and top wall-disk centres (see the module conventions)."""
    nw, lw, dw = scene.n_wall, scene.wall_spacing, scene.d_wall
    xs = np.arange(nw, dtype=np.float64) * lw
    bottom = [np.column_stack([xs, np.zeros(nw)])]
    top = [np.column_stack([xs + 0.5 * lw, np.full(nw, height)])]
    if scene.walls.rows == 2:
        bottom.append(np.column_stack([xs + 0.5 * lw, np.full(nw, -dw)]))
        top.append(np.column_stack([xs, np.full(nw, height + dw)]))
    return np.vstack(bottom), np.vstack(top)


def make_sample(scene) -> Sample:
    """Generate the sample of a scene (deterministic in ``scene.scene.seed``)."""
    rng = np.random.Generator(np.random.PCG64(scene.scene.seed))
    P = scene.particles
    n = P.n
    d = diameters(n, P.d_min, P.d_max, rng)
    p, px, ncol, nrow, y0 = _grid(scene)
    cap = ncol * nrow
    if n > cap:  # the scene validation already refuses this
        raise ValueError(f"{n} disks do not fit the {ncol} x {nrow} placement grid")
    full_rows, rest = divmod(n, ncol)
    sites = [np.arange(full_rows * ncol)]
    if rest:
        last = np.sort(rng.choice(ncol, size=rest, replace=False))
        sites.append(full_rows * ncol + last)
    site = np.concatenate(sites)
    order = rng.permutation(n)  # shuffle the sizes over the sites
    col = site % ncol
    row = site // ncol
    jit = JITTER_FRACTION * (p - P.d_max)
    jx = rng.uniform(-jit, jit, n)
    jy = rng.uniform(-jit, jit, n)
    x = (col + 0.5) * px + jx
    x = np.mod(x, scene.length)
    y = y0 + row * p + jy
    pos = np.column_stack([x, y])
    radius = 0.5 * d[order]
    bottom, top = wall_rows(scene, scene.height0)
    return Sample(position=pos, radius=radius, bottom_wall=bottom, top_wall=top,
                  wall_radius=0.5 * scene.d_wall, length=scene.length,
                  height=scene.height0)
