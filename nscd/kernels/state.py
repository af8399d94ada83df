"""The kernels' state, grouped into named tuples of arrays (numba takes them as
arguments and reads their fields like locals; docs/spec/style.md: arrays and scalars only).

Built by :mod:`nscd.solver` around the arrays of a :class:`nscd.solver.System`
(no copy: the kernels write into the System's arrays). Shapes: N grains, n_w
wall disks, C the contact-list capacity, Cs the super-list's, R the series rows
and S the steps of one :func:`nscd.kernels.step.advance` call, W the
window-record capacity.
"""
from __future__ import annotations

from collections import namedtuple

#: the grains: x (N, 2) [m], v (N, 2) [m/s], w (N,) [rad/s], rad (N,) [m],
#: inv_m (N,) [1/(kg/m)], inv_I (N,) [1/(kg m)]
Grains = namedtuple("Grains", "x v w rad inv_m inv_I")

#: the walls: ref (n_w, 2) disk centres at zero shift [m], rad (n_w,) [m], wall
#: (n_w,) int64 0 bottom / 1 top, shift (2, 2) [m] and vel (2, 2) [m/s] rows
#: bottom, top; pos (n_w, 2) the disk centres at the last list build [m]
Walls = namedtuple("Walls", "ref rad wall shift vel pos")

#: the candidate list and its warm start: ci, cj (C,) int64, rn, rt (C,) [N s/m];
#: the next list (ci2, cj2, rn2, rt2), the positions at the last build xref (N, 2)
#: [m], sref (2, 2) [m]; the super-list si, sj (Cs,) int64 (fixed mode)
ContactList = namedtuple("ContactList", "ci cj rn rt ci2 cj2 rn2 rt2 xref sref si sj")

#: the step's local problem (per candidate, C): xh (N, 2) the mid-step grain
#: centres [m]; frame nx, ny; dist, gap [m]; Delassus block wnn, wnt, wtt [m/kg] and
#: inverses inn, itt [kg/m]; activation shift [m/s]; mu; type int8 (T_*); flag int8
#: (F_*); order int64 (the iterated contacts, sweep order)
Geometry = namedtuple("Geometry", "xh nx ny dist gap wnn wnt wtt inn itt shift mu type flag order")

#: parameters and counters (layout.py): P float, IP int64, IS int64 state, FS float
#: state, ACC per-stage accumulators, st the last step's statistics (ST_*)
Control = namedtuple("Control", "P IP IS FS ACC st")

#: what one advance call writes out: series rows ser (R, N_S) and their steps
#: ser_step (R,) int64; the per-step solver record sst (S, N_SS); on a return code,
#: info (4,) int64 and finfo (1,)
Records = namedtuple("Records", "ser ser_step sst info finfo")

#: window-pair records (the coordination measured alike): i, j (W,) int64, strain
#: (W,) the latest strain at which the pair carried force [-], mark (C,) int64 the
#: record of each list slot + 1, count (1,) int64
Window = namedtuple("Window", "i j strain mark count")
