"""The trajectory-analysis driver: one run's trajectory -> summary dict + profiles.

``summarize(traj_path, scene, result, engine)`` is what ``xval.cli`` calls
after every run. The driver follows MDAnalysis' ``AnalysisBase``:
:meth:`ShearAnalysis._prepare` fixes the geometry and the profile grids,
:meth:`ShearAnalysis._single_frame` computes the per-frame observables of one
shear frame (pure functions of ``compare.observables`` / ``compare.coarse``),
and :meth:`ShearAnalysis._conclude` finds the steady window and averages.

Choices:

* Frames (stage 1) give mu, phi, z, the stresses and the profiles; the time
  series (stage 1 rows) give mu_wall, h_mean and, with the frames'
  gammadot*, the start of the steady state. Without series, the frames'
  contacts with the top wall give mu_wall and the frames' h give h_mean.
* Whole-sample stress: every contact (wall contacts included) over V = L h,
  plus the kinetic part about the coarse-grained velocity profile of the
  frame; mu = -<sigma_xy> / <sigma_yy>, the ratio of window means, its error
  by the delta method on the joint series (``compare.stats.ratio_mean``).
* Central band: between the wall rows' centre lines, minus ``band_margin`` d
  (2 d) next to each. phi, z, z_raw, rattler fraction, fabric and T are
  computed there.
* gammadot*: per frame, slope of the grains' v_x against y over the central
  half of the gap; its window mean and its error.
* Errors of window means (``compare.stats.mean_error``): from the integrated
  autocorrelation time of the series, with its effective sample count
  (``*_neff``); NaN, and the key listed in ``too_short``, when the series is
  shorter than 20 tau. Block averaging is kept as a diagnostic only
  (``blocking_plateau``, ``blocking_curves``).
* Steady start "auto": the latest MSER start of mu (the series' contact
  stress; the frames' total stress when the file has no series), gammadot*
  (frames), h and the kinetic energy (series). ``steady = False`` (averages
  NaN) when a series never becomes stationary or fewer than ``min_frames``
  frames remain.
* ``*_last_half``: plain means over the second half of the shear stage,
  whether steady or not (for smoke checks of quick runs; no error bars).
* Profiles: window averages of the per-frame 1D coarse-grained fields
  (Gaussian l = 1.5 d, grid l / 4) and of layer bins (d / 2); velocity is
  <momentum> / <mass>, mu(y) = -sigma_xy / sigma_yy of the averaged stress,
  T = <kinetic stress> / <mass>, z(y) = <z_num> / <z_den> (particle-weighted).
* Wall-perturbation fits on the steady layer-binned profiles (not the
  Gaussian-smoothed ones, which bias xi), y from the centre of the gap,
  leaving out ``fit_margin`` d next to each wall row: z(y) cosh form and
  v_x(y) sinh form (``compare.fits.wall_profile_fits``: weighted by per-bin
  errors from the frame series, errors by a block jackknife over frames)
  -> xi_z, xi_v, gamma_dot_star_sinh with ``*_err``, ``*_neff`` (blocks) and
  ``*_status`` (NaN and a reason when xi is not identified);
  ``gamma_dot_center_profile`` is the linear fit of the layer-binned steady
  v_x over the central half (no Gaussian smoothing). ``gamma_dot_measured``
  = 2 v / <h> (counter-moving bottom) or v / <h> (fixed), v the wall speed.
* ``/profiles`` also holds per-bin errors (``layer_*_err``, ``layer_*_neff``)
  and the common coordinate ``y_scaled`` = (y - y_c) / d, ``v_x_scaled`` =
  v_x / v_wall (attrs ``y_center``, ``v_wall``, ``datasets``).
* Further diagnostics in ``/profiles``: ``velocity_correlation`` (bins x bins)
  of the layer-binned v_x fluctuations over the window (docs/spec/method.md §5),
  and spatio-temporal maps over every shear frame: ``map_sigma_xy``,
  ``map_sigma_yy`` (internal moments of the bodies in each of ``n_slabs``
  sub-domains along x, over (L / n_slabs) h) and ``map_z`` (rattler-free z
  of each sub-domain), against ``map_strain``; the per-frame scalars
  ``frame_<key>`` (mu, sxy, syy, phi, z, a_c, theta_c, a_f, theta_f,
  gamma_dot_center, ...) for distributions and principal directions over strain;
  ``wall_fabric_bottom`` / ``wall_fabric_top`` (n_wall_disks, 3): per wall disk
  the window mean of ``G = z <n (x) n>`` (xx, xy, yy) of its force-bearing
  contacts with grains.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from xval.trajectory import ENERGY_TABLE, STAGE_SHEAR, TrajectoryError, open_trajectory, write_profiles

from . import coarse, energy, fits, observables as obs, stats

__all__ = ["AnalysisSettings", "ShearAnalysis", "SteadySummary", "summarize", "SUMMARY_KEYS"]

#: every key docs/spec/interfaces.md requires in summary.json
SUMMARY_KEYS = (
    "engine", "scene", "scene_hash", "engine_hash", "version", "n_particles", "d_nominal",
    "strain", "steps", "wall_time_s", "compression_time_s", "h0", "steady_from",
    "steady_detected", "steady", "mu", "mu_err", "mu_wall", "mu_wall_err", "phi", "phi_err",
    "z", "z_err", "z_raw", "rattler_fraction", "I_nominal", "I_center", "gamma_dot_nominal",
    "gamma_dot_center", "sigma_xx", "sigma_yy", "sigma_xy", "h_mean", "max_overlap",
    "mean_overlap", "solver",
)

_NAN = math.nan


@dataclass(frozen=True)
class AnalysisSettings:
    """Knobs of the analysis (defaults are the documented choices).

    Attributes:
        width_factor (float): coarse-graining Gaussian l [d].
        grid_per_width (int): profile points per l [-].
        layer_width (float): layer-bin width [d].
        band_margin (float): excluded width next to each wall row [d].
        force_fraction (float): force-bearing threshold (observables.FORCE_BEARING_FRACTION) [-].
        min_frames (int): fewest frames in the steady window [-].
        min_blocks (int): fewest blocks of a blocking level of the block-averaging
            diagnostics (``blocking_plateau``, ``blocking_curves``) [-].
        fit_margin (float): layer bins whose mean height lies within this distance of
            a wall row's centre line are left out of the cosh / sinh wall-perturbation
            fits [d] (grain centres are at least (d + d_w) / 2 from it).
        n_slabs (int): sub-domains along x of the spatio-temporal maps [-].
    """
    width_factor: float = coarse.DEFAULT_WIDTH_FACTOR
    grid_per_width: int = 4
    layer_width: float = 0.5
    band_margin: float = 2.0
    force_fraction: float = obs.FORCE_BEARING_FRACTION
    min_frames: int = 5
    min_blocks: int = 16
    fit_margin: float = 1.0
    n_slabs: int = 10


# per-frame scalar series the driver records
_FRAME_KEYS = ("strain", "time", "h", "sxx", "syy", "sxy", "syx", "cxx", "cyy", "cxy", "kxx", "kyy",
               "kxy", "phi", "z", "z_raw", "rattler_fraction", "a_c", "theta_c", "a_f", "theta_f",
               "T_xx", "T_yy", "T_xy", "gamma_dot_center", "wall_fx", "wall_fy", "n_contacts",
               "n_bearing", "fn_threshold", "y_bottom", "bxx", "byy", "bxy", "mxy", "myy",
               "z_window", "z_window_raw", "rattler_fraction_window")

# per-frame series stored in /profiles as frame_<key> (every shear frame)
_FRAME_SERIES_OUT = ("strain", "h", "mu", "sxy", "syy", "phi", "z", "z_raw", "rattler_fraction",
                     "a_c", "theta_c", "a_f", "theta_f", "gamma_dot_center", "T_xx", "T_yy",
                     "z_window", "z_window_raw")

# columns of the per-frame CG accumulator (see _single_frame)
_CG_COLS = ("mass", "px", "py", "phi", "cxx", "cxy", "cyx", "cyy", "kxx", "kxy", "kyx", "kyy",
            "z_num", "z_den", "zr_num", "zr_den", "fxx", "fxy", "fyx", "fyy", "f_den")
_LAYER_COLS = ("phi", "m", "px", "z_num", "z_den", "my", "zy")


@dataclass(frozen=True)
class SteadySummary:
    """Observables of the steady window (NaN where not steady).

    Attributes mirror the summary keys; see :meth:`to_dict`.
    """
    steady_from: float
    steady_detected: str
    steady: bool
    n_frames_used: int
    n_series_used: int
    values: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "values"}
        d.update(self.values)
        return d


class ShearAnalysis:
    """Analysis of the shear stage of one trajectory (AnalysisBase-like).

    Args:
        traj: an open :class:`xval.trajectory.Trajectory`.
        scene: the :class:`xval.scene.Scene` of the run.
        settings (AnalysisSettings): knobs.
        wall_speed (float | None): the top wall's speed v (EngineResult.wall_speed) for the
            scaled profiles [m/s]; None: the frames' mean top-wall v_x.

    Call :meth:`run`; results are in :attr:`summary` (a :class:`SteadySummary`),
    :attr:`frame_series` (per-frame scalars) and :attr:`profiles`.
    """

    def __init__(self, traj, scene, settings: AnalysisSettings | None = None,
                 wall_speed: float | None = None):
        self.traj = traj
        self.scene = scene
        self.settings = settings or AnalysisSettings()
        self._v_wall = wall_speed  # the top wall's speed v [m/s]; None: from the frames
        self._done = False

    # ---- results guarded until run() ------------------------------------
    def _need(self):
        if not self._done:
            raise RuntimeError("ShearAnalysis: call run() first")

    @property
    def summary(self) -> SteadySummary:
        self._need()
        return self._summary

    @property
    def profiles(self) -> dict[str, np.ndarray]:
        self._need()
        return self._profiles

    @property
    def frame_series(self) -> dict[str, np.ndarray]:
        self._need()
        return self._fs

    # ---- driver ---------------------------------------------------------
    def run(self) -> "ShearAnalysis":
        self._prepare()
        for k in self._frame_index:
            self._single_frame(self.traj.frame(int(k)))
        self._conclude()
        self._done = True
        return self

    def _prepare(self) -> None:
        t, sc, st = self.traj, self.scene, self.settings
        self.d = sc.d
        self.L = t.length
        self.N = t.n_grains
        self.nb = t.n_bottom
        self.radius = np.asarray(t.radius[: self.N], np.float64)
        self.body_radius = np.asarray(t.radius, np.float64)
        self.mass = obs.grain_mass(self.radius, sc.particles.density)
        self.width = st.width_factor * self.d
        self._frame_index = np.nonzero(np.asarray(t.stage) == STAGE_SHEAR)[0]
        # y range of the grid: wall rows' centre lines over the shear frames
        wr = t.wall_reference
        y_b_ref = float(wr[0, 1]) if self.nb else 0.0
        y_t_ref = float(wr[self.nb, 1]) if t.n_top else y_b_ref + sc.height0
        if len(self._frame_index):
            w = t.f["walls"]
            bs = w["bottom_shift"][: t.n_frames][self._frame_index, 1]
            ts = w["top_shift"][: t.n_frames][self._frame_index, 1]
            lo, hi = y_b_ref + float(bs.min()), y_t_ref + float(ts.max())
        else:
            lo, hi = y_b_ref, y_t_ref
        self.y_lo, self.y_hi = lo, hi
        self.grid = coarse.profile_grid(lo, hi, self.width, st.grid_per_width)
        self.edges = coarse.layer_edges(lo, hi, st.layer_width * self.d)
        self._rows: dict[str, list] = {k: [] for k in _FRAME_KEYS}
        self._cg: list[np.ndarray] = []
        self._layers: list[np.ndarray] = []
        self._maps: list[np.ndarray] = []
        self._wall_fabric: list[np.ndarray] = []

    def _single_frame(self, fr) -> None:
        st = self.settings
        N, L = self.N, self.L
        pos = np.asarray(fr.position, np.float64)
        vel = np.asarray(fr.velocity, np.float64)
        bodies = np.vstack([pos, np.asarray(fr.wall_position, np.float64).reshape(-1, 2)])
        h = fr.h
        y_b = (float(self.traj.wall_reference[0, 1]) + float(fr.bottom_shift[1])) if self.nb else self.y_lo
        y_t = y_b + h
        c = fr.contacts
        ci = np.asarray(c["i"], np.int64)
        cj = np.asarray(c["j"], np.int64)
        f = np.asarray(c["force"], np.float64).reshape(-1, 2)
        l = np.asarray(c["branch"], np.float64).reshape(-1, 2)
        fn = np.asarray(c["normal_force"], np.float64)
        act = np.asarray(c["active"])
        bearing = obs.force_bearing(fn, act, st.force_fraction)
        pos_act = act.astype(bool) & (fn > 0)
        thr = st.force_fraction * float(fn[pos_act].mean()) if pos_act.any() else _NAN
        counts = obs.coordination(ci, cj, bearing, N)
        ratt = obs.rattlers(ci, cj, bearing, N)
        r_body = np.concatenate([ratt, np.zeros(len(bodies) - N, bool)])
        bear_free = bearing & ~r_body[ci] & ~r_body[cj]
        counts_free = obs.coordination(ci, cj, bear_free, N)

        prof = coarse.coarse_grain_profile(
            self.grid, L, self.width, position=pos, velocity=vel, radius=self.radius,
            mass=self.mass, body_position=bodies, ci=ci, force=f, branch=l, bearing=bearing,
            counts=counts, counts_free=counts_free, rattler=ratt)
        vfill = np.where(np.isfinite(prof.velocity), prof.velocity, 0.0)
        v_mean = coarse.interpolate(self.grid, vfill, pos[:, 1])
        V = L * h
        s_c = obs.contact_stress(f, l, V)
        s_k = obs.kinetic_stress(self.mass, vel, v_mean, V)
        s = s_c + s_k
        y0, y1 = obs.central_band(y_b, y_t, self.d, st.band_margin)
        in_band = (pos[:, 1] >= y0) & (pos[:, 1] < y1)
        phi = obs.packing_fraction(pos[:, 1], self.radius, y0, y1, L)
        # central-band stress: exact branch clipping, and the internal-moment route
        M = obs.internal_moments(ci, cj, f, l, self.body_radius)
        if y1 > y0:
            Vb = L * (y1 - y0)
            wb = obs.branch_fraction_in_band(bodies[ci, 1], l[:, 1], y0, y1)
            s_b = obs.contact_stress(f, l, Vb, wb) + obs.kinetic_stress(self.mass, vel, v_mean, Vb, in_band)
            s_m = obs.moment_stress(M, Vb, (bodies[:, 1] >= y0) & (bodies[:, 1] < y1))
        else:
            s_b = s_m = np.full((2, 2), np.nan)
        z_raw, z, rf = obs.coordination_stats(counts, ratt, in_band, counts_free)
        zw_raw, zw, rfw = _window_coordination(fr.window_pairs, N, in_band)
        nrm = obs.contact_normals(l)
        mid_y = bodies[ci, 1] - 0.5 * l[:, 1]
        sel = bearing & (mid_y >= y0) & (mid_y < y1)
        a_c, th_c = obs.anisotropy(obs.fabric(nrm[sel]))
        a_f, th_f = obs.anisotropy(obs.force_fabric(nrm[sel], fn[sel]))
        T = obs.granular_temperature(vel - v_mean, in_band)
        gd = stats.central_shear_rate(pos[:, 1], vel[:, 0], y_b, y_t).slope
        # grains' force on the top wall from the stored contacts
        top0 = N + self.nb
        on_top_j = (cj >= top0) & (ci < N)
        on_top_i = (ci >= top0) & (cj < N)
        wf = -f[on_top_j].sum(axis=0) + f[on_top_i].sum(axis=0)

        row = dict(strain=fr.strain, time=fr.time, h=h, sxx=s[0, 0], syy=s[1, 1], sxy=s[0, 1],
                   syx=s[1, 0], cxx=s_c[0, 0], cyy=s_c[1, 1], cxy=s_c[0, 1], kxx=s_k[0, 0],
                   kyy=s_k[1, 1], kxy=s_k[0, 1], phi=phi, z=z, z_raw=z_raw, rattler_fraction=rf,
                   a_c=a_c, theta_c=th_c, a_f=a_f, theta_f=th_f, T_xx=T[0, 0], T_yy=T[1, 1],
                   T_xy=T[0, 1], gamma_dot_center=gd, wall_fx=wf[0], wall_fy=wf[1],
                   n_contacts=len(ci), n_bearing=int(bearing.sum()), fn_threshold=thr,
                   y_bottom=y_b, bxx=s_b[0, 0], byy=s_b[1, 1], bxy=s_b[0, 1],
                   mxy=s_m[0, 1], myy=s_m[1, 1], z_window=zw, z_window_raw=zw_raw,
                   rattler_fraction_window=rfw)
        for k in _FRAME_KEYS:
            self._rows[k].append(float(row[k]))
        ny = len(self.grid)
        self._cg.append(np.column_stack([
            prof.mass, prof.momentum, prof.phi, prof.stress_contact.reshape(ny, 4),
            prof.stress_kinetic.reshape(ny, 4), prof.z_num, prof.z_den, prof.zraw_num,
            prof.zraw_den, prof.fabric_num.reshape(ny, 4), prof.fabric_den]))
        # per wall disk: sum over its force-bearing contacts with grains of n (x) n
        nw = len(bodies) - N
        wi = np.where(ci >= N, ci, cj) - N
        wsel = bearing & ((ci >= N) ^ (cj >= N))
        gw = np.zeros((nw, 3))
        if wsel.any():
            nn = nrm[wsel]
            k = wi[wsel]
            for q, (a, b) in enumerate(((0, 0), (0, 1), (1, 1))):
                gw[:, q] = np.bincount(k, weights=nn[:, a] * nn[:, b], minlength=nw)
        self._wall_fabric.append(gw)
        # spatio-temporal maps: sub-domains along x (whole gap), internal-moment route
        ns = st.n_slabs
        ks = np.minimum((np.mod(bodies[:, 0], L) * (ns / L)).astype(np.int64), ns - 1)
        Vs = L / ns * h
        kg = ks[:N][~ratt]
        with np.errstate(invalid="ignore", divide="ignore"):
            zs = (np.bincount(kg, weights=counts_free[~ratt].astype(np.float64), minlength=ns)
                  / np.bincount(kg, minlength=ns))
        self._maps.append(np.stack([np.bincount(ks, weights=M[:, 0, 1], minlength=ns) / Vs,
                                    np.bincount(ks, weights=M[:, 1, 1], minlength=ns) / Vs, zs]))
        e = self.edges
        lphi = coarse.layer_packing_fraction(e, pos[:, 1], self.radius, L)
        _, lm = coarse.layer_mean(e, pos[:, 1], np.zeros(N), self.mass)
        lpx, _ = coarse.layer_mean(e, pos[:, 1], vel[:, 0], self.mass)
        keep = ~ratt
        lz, lzd = coarse.layer_mean(e, pos[keep, 1], counts_free[keep].astype(np.float64))
        # per-bin sums for the mean heights (fit abscissae): m y over every grain, y over non-rattlers
        lym, _ = coarse.layer_mean(e, pos[:, 1], pos[:, 1], self.mass)
        lyz, _ = coarse.layer_mean(e, pos[keep, 1], pos[keep, 1])
        self._layers.append(np.column_stack([lphi, lm, np.nan_to_num(lpx) * lm,
                                             np.nan_to_num(lz) * lzd, lzd, np.nan_to_num(lym) * lm,
                                             np.nan_to_num(lyz) * lzd]))

    # ---- conclusion -------------------------------------------------------
    def _series(self) -> dict[str, np.ndarray]:
        try:
            s = self.traj.series()
        except Exception:  # a file without series columns
            return {}
        if not s or "strain" not in s or len(s["strain"]) == 0:
            return {}
        if "stage" in s:
            sel = np.asarray(s["stage"]) == STAGE_SHEAR
            s = {k: np.asarray(v)[sel] for k, v in s.items()}
        return s if len(s["strain"]) else {}

    def _energy_samples(self) -> dict[str, np.ndarray] | None:
        """The MD engines' per-frame energy table (None where the file has none)."""
        try:
            return self.traj.table(ENERGY_TABLE)
        except TrajectoryError:  # NSCD, or a file from before the table
            return None

    def _conclude(self) -> None:
        st, sc = self.settings, self.scene
        fs = {k: np.asarray(v, np.float64) for k, v in self._rows.items()}
        fs["mu"] = np.divide(-fs["sxy"], fs["syy"], out=np.full(len(fs["sxy"]), np.nan),
                             where=fs["syy"] != 0)
        self._fs = fs
        ser = self._series()
        self._ser = ser
        n_f = len(fs["strain"])

        # -- steady start
        if isinstance(sc.run.steady_from, str):
            detected = "auto"
            axes, series = {}, {}
            if n_f:
                axes["gamma_dot_center"] = fs["strain"]
                series["gamma_dot_center"] = fs["gamma_dot_center"]
            if ser:
                sx = np.asarray(ser["strain"], np.float64)
                if "stress_contact" in ser:
                    scs = np.asarray(ser["stress_contact"], np.float64).reshape(len(sx), -1)
                    with np.errstate(divide="ignore", invalid="ignore"):
                        axes["mu_series"], series["mu_series"] = sx, -scs[:, 2] / scs[:, 1]
                for name in ("h", "kinetic_energy"):
                    if name in ser:
                        axes[name], series[name] = sx, np.asarray(ser[name], np.float64)
            if n_f and "mu_series" not in series:
                axes["mu_frames"] = fs["strain"]
                series["mu_frames"] = fs["mu"]
            start, starts = stats.steady_start(axes, series) if series else (_NAN, {})
        else:
            detected = "user"
            start, starts = float(sc.run.steady_from), {}
        win = fs["strain"] >= start if math.isfinite(start) else np.zeros(n_f, bool)
        steady = bool(math.isfinite(start) and win.sum() >= st.min_frames)
        if ser and math.isfinite(start):
            swin = np.asarray(ser["strain"], np.float64) >= start
        else:
            swin = np.zeros(len(ser.get("strain", [])), bool)
        self._win = win
        vals = self._averages(fs, ser, win, swin, steady)
        vals["steady_start_by_series"] = starts
        # the energy balance over the whole shear stage (steady or not)
        v_top, _ = self._wall_speed()
        v_top = v_top if math.isfinite(v_top) else 0.0
        v_bot = -v_top if sc.walls.bottom == "counter" else 0.0
        vals["energy_balance"] = energy.balance(ser, v_top, v_bot, self._energy_samples())
        vals.update(self._last_half(fs, ser))
        self._summary = SteadySummary(steady_from=start, steady_detected=detected, steady=steady,
                                      n_frames_used=int(win.sum()) if steady else 0,
                                      n_series_used=int(swin.sum()) if steady else 0,
                                      values=vals)
        # profiles: the steady window, or every shear frame when not steady
        pw = win if steady else np.ones(n_f, bool)
        self._profiles, self._profile_attrs = self._average_profiles(pw)
        if steady and self._profiles:
            vals.update(self._profile_fits(fs, win))
        else:
            vals.update(_profile_fit_defaults("not steady" if not steady else "no profiles"))
        self._profile_attrs.update(steady=steady, steady_from=start if math.isfinite(start) else None)

    def _averages(self, fs, ser, win, swin, steady) -> dict[str, Any]:
        """Window means with errors (``compare.stats.mean_error``): every ``K_err`` has
        ``K_neff``; keys whose series is too short for an error (n < 20 tau) get
        ``K_err`` NaN and are listed in ``too_short``."""
        sc = self.scene
        out: dict[str, Any] = {}
        rho, sigma = sc.particles.density, sc.pressure
        keys_err = ("mu", "mu_wall", "phi", "z", "z_raw", "z_window", "z_window_raw",
                    "rattler_fraction_window", "rattler_fraction", "gamma_dot_center",
                    "h_mean", "mu_contact_series", "a_c", "I_center", "mu_center", "sigma_xx",
                    "sigma_yy", "sigma_xy", "sigma_yx", "sigma_xx_series", "sigma_yy_series",
                    "sigma_xy_series", "xi_z", "xi_v", "gamma_dot_star_sinh")
        nan_keys = ("mu", "mu_wall", "phi", "z", "z_raw", "z_window", "z_window_raw",
                    "rattler_fraction_window", "rattler_fraction", "I_center",
                    "gamma_dot_center", "sigma_xx", "sigma_yy", "sigma_xy", "sigma_yx",
                    "sigma_kinetic_xx", "sigma_kinetic_yy", "sigma_kinetic_xy", "h_mean",
                    "mu_contact_series", "mu_wall_frames", "a_c", "theta_c", "a_f", "theta_f",
                    "T_xx", "T_yy", "T_xy", "fn_threshold_mean", "stress_angle", "mu_center",
                    "mu_center_moments", "sigma_center_yy", "gamma_dot_center_profile", "xi_z",
                    "xi_v", "gamma_dot_star_sinh", "sigma_xx_series", "sigma_yy_series",
                    "sigma_xy_series")
        for k in nan_keys:
            out[k] = _NAN
        for k in keys_err:
            out[k + "_err"] = _NAN
            out[k + "_neff"] = _NAN
            out[k + "_dof"] = out[k + "_sd"] = _NAN
        out["too_short"] = []
        out["not_stationary"] = []
        out["drift_p"] = {}
        out["error_method"] = (f"integrated autocorrelation time, window M >= {stats.WINDOW_C:g} tau, "
                               f"too short when n < {stats.MIN_RATIO:g} tau (compare.stats.mean_error)")
        out["blocking_plateau"] = {}
        out["blocking_curves"] = {}
        out["stress_series_check"] = {}
        out["z_profile_fit"] = {}
        out["vx_profile_fit"] = {}
        out["mu_wall_source"] = ""
        out["gamma_dot_nominal"] = sc.shear_rate
        out["I_nominal"] = sc.inertial_number
        out["z_window_strain"] = float(getattr(self.traj, "window_strain", _NAN))
        out["z_window_frames"] = 0
        out["z_window_status"] = "not steady"
        if not steady:
            return out

        def put(key, mean, e: stats.MeanError):
            out[key], out[key + "_err"], out[key + "_neff"] = mean, e.se, e.n_eff
            out[key + "_dof"], out[key + "_sd"], out["drift_p"][key] = e.dof_window, e.sd, e.drift_p
            if e.too_short:
                out["too_short"].append(key)
            if e.drift_p < stats.DRIFT_ALPHA:
                out["not_stationary"].append(key)

        def put_mean(key, x):
            e = stats.mean_error(x)
            put(key, e.mean, e)
            return e

        w = {k: v[win] for k, v in fs.items()}
        plateau = {}
        mu, _, e = stats.ratio_mean(-w["sxy"], w["syy"])
        put("mu", mu, e)
        plateau["mu"] = stats.blocking((-w["sxy"] - mu * w["syy"]) / np.mean(w["syy"])).plateau
        for key, col in (("sigma_xx", "sxx"), ("sigma_yy", "syy"), ("sigma_xy", "sxy"),
                         ("sigma_yx", "syx"), ("z_raw", "z_raw"),
                         ("rattler_fraction", "rattler_fraction")):
            put_mean(key, w[col])
        for key, col in (("sigma_kinetic_xx", "kxx"), ("sigma_kinetic_yy", "kyy"),
                         ("sigma_kinetic_xy", "kxy"), ("a_f", "a_f"),
                         ("T_xx", "T_xx"), ("T_yy", "T_yy"), ("T_xy", "T_xy"),
                         ("fn_threshold_mean", "fn_threshold")):
            x = w[col]
            x = x[np.isfinite(x)]
            out[key] = float(x.mean()) if len(x) else _NAN
        # mean directions: average the deviator (a cos 2 theta, a sin 2 theta), not the angles
        for a_key, t_key in (("a_c", "theta_c"), ("a_f", "theta_f")):
            a, t = w[a_key], w[t_key]
            ok = np.isfinite(a) & np.isfinite(t)
            if ok.any():
                out[t_key] = float(0.5 * math.atan2(np.mean(a[ok] * np.sin(2 * t[ok])),
                                                    np.mean(a[ok] * np.cos(2 * t[ok]))) % math.pi)
        sm = np.array([[out["sigma_xx"], 0.5 * (out["sigma_xy"] + out["sigma_yx"])],
                       [0.5 * (out["sigma_xy"] + out["sigma_yx"]), out["sigma_yy"]]])
        # major principal (compressive) direction of the mean stress, [0, pi) from +x
        out["stress_angle"] = obs.anisotropy(sm)[1]
        for key in ("phi", "z", "gamma_dot_center", "a_c"):
            put_mean(key, w[key])
            plateau[key] = stats.blocking(w[key], self.settings.min_blocks).plateau
        out.update(self._window_averages(w, put_mean))
        fac = sc.d * math.sqrt(rho / sigma)
        out["I_center"] = out["gamma_dot_center"] * fac
        out["I_center_err"] = out["gamma_dot_center_err"] * fac
        out["I_center_neff"] = out["gamma_dot_center_neff"]
        out["I_center_dof"] = out.get("gamma_dot_center_dof", _NAN)
        out["I_center_sd"] = out.get("gamma_dot_center_sd", _NAN) * fac
        if "gamma_dot_center" in out["not_stationary"]:
            out["not_stationary"].append("I_center")
        if "gamma_dot_center" in out["too_short"]:
            out["too_short"].append("I_center")
        r, _, e = stats.ratio_mean(-w["bxy"], w["byy"])
        put("mu_center", r, e)
        out["mu_center_moments"], _, _ = stats.ratio_mean(-w["mxy"], w["myy"])
        out["sigma_center_yy"] = float(np.nanmean(w["byy"])) if np.isfinite(w["byy"]).any() else _NAN
        out["blocking_curves"] = {}
        for key in ("phi", "z", "gamma_dot_center"):
            b = stats.blocking(w[key], self.settings.min_blocks)
            out["blocking_curves"][key] = {"block_sizes": b.block_sizes.tolist(),
                                           "se": b.se_levels.tolist(), "level": b.level}
        out["mu_wall_frames"], _, _ = stats.ratio_mean(-w["wall_fx"], w["wall_fy"])
        # series: mu_wall, h_mean, contact-stress mu and components (cross-check of the frames)
        if ser and swin.sum() >= 2:
            s = {k: np.asarray(v)[swin] for k, v in ser.items()}
            if "wall_force_top" in s:
                wft = np.asarray(s["wall_force_top"], np.float64).reshape(-1, 2)
                r, _, e = stats.ratio_mean(-wft[:, 0], wft[:, 1])
                put("mu_wall", r, e)
                plateau["mu_wall"] = stats.blocking(
                    (-wft[:, 0] - r * wft[:, 1]) / np.mean(wft[:, 1])).plateau
            if "h" in s:
                put_mean("h_mean", s["h"])
            if "stress_contact" in s:
                scs = np.asarray(s["stress_contact"], np.float64).reshape(len(s["strain"]), -1)
                r, _, e = stats.ratio_mean(-scs[:, 2], scs[:, 1])
                put("mu_contact_series", r, e)
                ser_e = {}
                for q, comp in enumerate(("xx", "yy", "xy")):
                    ser_e[comp] = put_mean("sigma_%s_series" % comp, scs[:, q])
                out["stress_series_check"] = self._stress_series_check(w, ser_e)
        if not math.isfinite(out["mu_wall"]):
            r, _, e = stats.ratio_mean(-w["wall_fx"], w["wall_fy"])
            put("mu_wall", r, e)
            out["mu_wall_source"] = "frames"
        else:
            out["mu_wall_source"] = "series"
        if not math.isfinite(out["h_mean"]):
            put_mean("h_mean", w["h"])
        out["blocking_plateau"] = plateau
        return out

    def _window_averages(self, w, put_mean) -> dict[str, Any]:
        """z_window, z_window_raw (with errors) over the steady frames whose window was recorded."""
        wz = w["z_window"]
        has = np.isfinite(wz)
        ws = float(getattr(self.traj, "window_strain", _NAN))
        info = {"z_window_strain": ws, "z_window_frames": int(has.sum())}
        if has.any():
            for key in ("z_window", "z_window_raw", "rattler_fraction_window"):
                put_mean(key, w[key][has])
            info["z_window_status"] = ("ok" if has.all() else
                                       f"ok ({int(has.sum())} of {len(has)} steady frames recorded)")
        elif not math.isfinite(ws):
            info["z_window_status"] = "no window record (trajectory written before /window_contacts)"
        else:
            info["z_window_status"] = "no steady frame has its window recorded (the engine did not fill it)"
        return info

    @staticmethod
    def _stress_series_check(w, ser_e) -> dict[str, Any]:
        """Frames' contact stress against the engine's own series (same window), per component.

        Per component: the two means, their errors (each its own honest error:
        the frames are sparse, the series dense), the difference, its combined
        error ``sqrt(err_f^2 + err_s^2)``, ``ratio`` = |difference| / combined
        error, and ``ok`` (False when ratio > 3; None when an error is missing).
        """
        out: dict[str, Any] = {"compared": "frames' contact stress (cxx, cyy, cxy = sum f_x l_y / V) "
                                           "vs the series stress_contact (xx, yy, xy)", "bound": 3.0}
        bad = []
        for comp, col in (("xx", "cxx"), ("yy", "cyy"), ("xy", "cxy")):
            ef, es = stats.mean_error(w[col]), ser_e[comp]
            diff = ef.mean - es.mean
            comb = math.hypot(ef.se, es.se)
            # exact series (errors 0): rounding of the two sums is not a difference
            scale = max(comb, 1e-9 * max(abs(ef.mean), abs(es.mean)))
            if not math.isfinite(comb):
                ratio = _NAN  # an error is missing (too short): no verdict
            else:
                ratio = abs(diff) / scale if scale > 0 else 0.0
            ok = bool(ratio <= 3.0) if math.isfinite(comb) else None
            if ok is False:
                bad.append(comp)
            out[comp] = {"frames": ef.mean, "frames_err": ef.se, "frames_neff": ef.n_eff,
                         "series": es.mean, "series_err": es.se, "series_neff": es.n_eff,
                         "difference": diff, "combined_err": comb, "ratio": ratio, "ok": ok}
        oks = [out[c]["ok"] for c in ("xx", "yy", "xy")]
        out["ok"] = False if bad else (None if None in oks else True)
        out["differ"] = bad
        return out

    def _last_half(self, fs, ser) -> dict[str, float]:
        """Plain means over the second half of the shear stage, steady or not (smoke checks)."""
        out = {k: _NAN for k in ("mu_last_half", "mu_wall_last_half", "phi_last_half", "z_last_half")}
        if len(fs["strain"]):
            half = 0.5 * float(np.max(fs["strain"]))
            w = fs["strain"] >= half
            with np.errstate(invalid="ignore", divide="ignore"):
                out["mu_last_half"] = float(-np.mean(fs["sxy"][w]) / np.mean(fs["syy"][w]))
                for key in ("phi", "z"):
                    x = fs[key][w]
                    out[key + "_last_half"] = float(np.nanmean(x)) if np.isfinite(x).any() else _NAN
        if ser and "wall_force_top" in ser:
            sx = np.asarray(ser["strain"], np.float64)
            wft = np.asarray(ser["wall_force_top"], np.float64).reshape(len(sx), -1)
            w = sx >= 0.5 * float(np.max(sx))
            with np.errstate(invalid="ignore", divide="ignore"):
                out["mu_wall_last_half"] = float(-np.mean(wft[w, 0]) / np.mean(wft[w, 1]))
        return out

    def _profile_fits(self, fs, win) -> dict[str, Any]:
        """Wall-perturbation fits (cosh z, sinh v_x) of the steady layer profiles, and gammadot*.

        ``compare.fits.wall_profile_fits`` on the per-frame layer sums of the window
        (bins d / 2, y from the mean centre of the gap, bins within ``fit_margin`` d of
        a wall row left out); errors by a block jackknife over frames, ``*_neff`` the
        number of blocks; NaN and a ``*_status`` reason when xi is not identified.
        """
        p = self._profiles
        h = float(np.mean(fs["h"][win]))
        y_b = float(np.mean(fs["y_bottom"][win]))
        yc = y_b + 0.5 * h
        out: dict[str, Any] = _profile_fit_defaults("")
        lin = stats.central_shear_rate(p["layer_y"], p["layer_v_x"], y_b, y_b + h)
        out["gamma_dot_center_profile"] = lin.slope
        lay = np.asarray(self._layers)[win]
        frames = {"m": lay[:, :, 1], "px": lay[:, :, 2], "z_num": lay[:, :, 3], "z_den": lay[:, :, 4],
                  "y_m": lay[:, :, 5] - yc * lay[:, :, 1], "y_z": lay[:, :, 6] - yc * lay[:, :, 4]}
        r = fits.wall_profile_fits(p["layer_y"] - yc, frames, 0.5 * h, self.settings.fit_margin * self.d,
                                   float(self.edges[1] - self.edges[0]))
        rv, rz = r["v"], r["z"]
        for dct in (rv, rz):
            dct["method"] = _FIT_METHOD
            dct["margin_d"] = self.settings.fit_margin
        out["z_profile_fit"], out["vx_profile_fit"] = rz, rv
        for key, dct, name in (("xi_z", rz, "xi"), ("xi_v", rv, "xi"),
                               ("gamma_dot_star_sinh", rv, "gamma_dot_star")):
            out[key], out[key + "_err"] = dct[name], dct[name + "_err"]
            out[key + "_neff"] = float(dct["n_blocks"]) if math.isfinite(dct[name + "_err"]) else _NAN
        out["xi_z_status"], out["xi_v_status"] = rz["status"], rv["status"]
        if not math.isfinite(rv["gamma_dot_star"]):
            out["gamma_dot_star_sinh_status"] = rv["status"]
        elif rv["status"] == "ok":
            out["gamma_dot_star_sinh_status"] = "ok"
        else:  # the central slope of the degenerate (polynomial-like) fit
            out["gamma_dot_star_sinh_status"] = "ok; xi " + rv["status"]
        out["profile_fit_errors"] = (rv["error_status"] if rv["error_status"] == rz["error_status"]
                                     else f"v_x: {rv['error_status']}; z: {rz['error_status']}")
        return out

    def _average_profiles(self, sel) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        attrs = {"width": self.width, "grid_spacing": float(self.grid[1] - self.grid[0]),
                 "layer_width": float(self.edges[1] - self.edges[0]),
                 "n_frames": int(np.sum(sel)), "kernel": "gaussian",
                 "z_weighting": "particle"}
        if not len(self._cg) or not np.any(sel):
            return {}, attrs
        a = np.mean(np.asarray(self._cg)[sel], axis=0)
        col = {k: a[:, q] for q, k in enumerate(_CG_COLS)}
        y = self.grid
        with np.errstate(divide="ignore", invalid="ignore"):
            m = col["mass"]
            good = m > 1e-9 * m.max() if m.max() > 0 else np.zeros(len(m), bool)
            vx = np.where(good, col["px"] / m, np.nan)
            vy = np.where(good, col["py"] / m, np.nan)
            sxx = col["cxx"] + col["kxx"]
            syy = col["cyy"] + col["kyy"]
            sxy = col["cxy"] + col["kxy"]
            syx = col["cyx"] + col["kyx"]
            mu = -sxy / syy
            Txx = np.where(good, col["kxx"] / m, np.nan)
            Tyy = np.where(good, col["kyy"] / m, np.nan)
            Txy = np.where(good, col["kxy"] / m, np.nan)
            z = col["z_num"] / col["z_den"]
            z_raw = col["zr_num"] / col["zr_den"]
            fd = col["f_den"]
            fxx, fxy, fyy = col["fxx"] / fd, col["fxy"] / fd, col["fyy"] / fd
        dy = float(y[1] - y[0])
        rate = coarse.centred_gradient(vx, dy)
        e = self.edges
        lay = np.asarray(self._layers)[sel]
        # layer profiles with per-bin errors from each bin's correlated frame series
        lvx, lvx_err, lvx_neff = fits.layer_profile(lay[:, :, 2], lay[:, :, 1])
        lz, lz_err, lz_neff = fits.layer_profile(lay[:, :, 3], lay[:, :, 4])
        lphi = np.full((3, lay.shape[1]), np.nan)
        for b in range(lay.shape[1]):
            me = stats.mean_error(lay[:, b, 0])
            lphi[:, b] = me.mean, me.se, me.n_eff
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # empty bins: NaN
            lv = lay[:, :, 2] / lay[:, :, 1]  # (frames, bins) layer v_x
            dv = lv - np.nanmean(lv, axis=0)
            sd = np.sqrt(np.nanmean(dv ** 2, axis=0))
            corr = np.einsum("fa,fb->ab", np.nan_to_num(dv), np.nan_to_num(dv)) / len(lv)
            corr = corr / np.outer(sd, sd)
        mp = np.asarray(self._maps)
        prof = {"y": y, "v_x": vx, "v_y": vy, "phi": col["phi"], "rho": m, "z": z, "z_raw": z_raw,
                "mu": mu, "T": 0.5 * (Txx + Tyy), "T_xx": Txx, "T_yy": Tyy, "T_xy": Txy,
                "strain_rate": rate, "sigma_xx": sxx, "sigma_yy": syy, "sigma_xy": sxy,
                "sigma_yx": syx, "sigma_contact_xx": col["cxx"], "sigma_contact_yy": col["cyy"],
                "sigma_contact_xy": col["cxy"], "sigma_kinetic_xx": col["kxx"],
                "sigma_kinetic_yy": col["kyy"], "sigma_kinetic_xy": col["kxy"],
                "fabric_xx": fxx, "fabric_xy": fxy, "fabric_yy": fyy,
                "layer_y": 0.5 * (e[1:] + e[:-1]), "layer_phi": lphi[0], "layer_v_x": lvx,
                "layer_z": lz, "layer_phi_err": lphi[1], "layer_v_x_err": lvx_err,
                "layer_z_err": lz_err, "layer_phi_neff": lphi[2], "layer_v_x_neff": lvx_neff,
                "layer_z_neff": lz_neff, "velocity_correlation": corr,
                "map_strain": self._fs["strain"], "map_sigma_xy": mp[:, 0], "map_sigma_yy": mp[:, 1],
                "map_z": mp[:, 2]}
        gw = np.mean(np.asarray(self._wall_fabric)[sel], axis=0)  # z <n (x) n> per wall disk
        nb = self.nb
        prof["wall_fabric_bottom"], prof["wall_fabric_top"] = gw[:nb], gw[nb:]
        for k in _FRAME_SERIES_OUT:
            prof["frame_" + k] = self._fs[k]
        # per-frame layer sums of every shear frame (compare.profiles: the L2 distance's bootstrap)
        lay_all = np.asarray(self._layers)
        prof["frame_layer_mass"], prof["frame_layer_momentum"] = lay_all[:, :, 1], lay_all[:, :, 2]
        # common coordinate for engine comparisons: (y - y_c) / d, v_x / v_wall
        fs = self._fs
        y_c = float(np.mean(fs["y_bottom"][sel] + 0.5 * fs["h"][sel]))
        v_wall, v_src = self._wall_speed()
        prof["y_scaled"] = (prof["layer_y"] - y_c) / self.d
        with np.errstate(divide="ignore", invalid="ignore"):
            prof["layer_y_mean"] = lay[:, :, 5].sum(axis=0) / lay[:, :, 1].sum(axis=0)
        prof["v_x_scaled"] = lvx / v_wall
        prof["v_x_scaled_err"] = lvx_err / abs(v_wall)
        prof["y_cg_scaled"] = (y - y_c) / self.d
        prof["v_x_cg_scaled"] = vx / v_wall
        attrs.update(y_center=y_c, d=self.d, v_wall=v_wall, v_wall_source=v_src,
                     bottom_wall=self.scene.walls.bottom, datasets=_PROFILE_DATASETS)
        return prof, attrs

    def _wall_speed(self) -> tuple[float, str]:
        """The top wall's speed v [m/s] and its source: the engine's (EngineResult), else the frames'."""
        v = self._v_wall
        if v is not None and math.isfinite(v) and v != 0:
            return float(v), "engine result"
        tv = np.asarray(self.traj.f["walls"]["top_velocity"][: self.traj.n_frames], np.float64)
        tv = tv[self._frame_index, 0] if len(self._frame_index) else np.zeros(0)
        v = float(np.mean(tv)) if len(tv) else _NAN
        return (v if v != 0 else _NAN), "frames (top wall v_x)"


def _window_coordination(pairs, n_grains: int, in_band: np.ndarray) -> tuple[float, float, float]:
    """z_window_raw, z_window and its rattler fraction of one frame from its window pairs.

    The pairs (``Frame.window_pairs``: distinct body pairs that carried force at some
    engine step within ``run.z_window`` strain before the frame) are counted exactly as
    the frame's force-bearing contacts are for z_raw and z: per grain (wall pairs
    count for the grain), rattlers removed recursively (fewer than 2 pairs), over the
    grains of the central band at the frame. NaN when the window was not recorded.
    """
    if pairs is None:
        return _NAN, _NAN, _NAN
    wi, wj = (np.asarray(a, np.int64).ravel() for a in pairs)
    on = np.ones(len(wi), bool)
    counts = obs.coordination(wi, wj, on, n_grains)
    ratt = obs.rattlers(wi, wj, on, n_grains)
    nb = int(max(wi.max(initial=-1), wj.max(initial=-1), n_grains - 1)) + 1
    r_body = np.concatenate([ratt, np.zeros(nb - n_grains, bool)])
    free = obs.coordination(wi, wj, ~r_body[wi] & ~r_body[wj], n_grains)
    return obs.coordination_stats(counts, ratt, in_band, free)


_FIT_METHOD = ("weighted least squares of the layer-binned window profiles (per-bin errors "
               "from each bin's correlated frame series), variable projection in xi; errors by a "
               "delete-one-block jackknife over contiguous frame blocks of >= 5 tau")


#: /profiles datasets of the layer profiles and the common coordinate (also in the group attrs)
_PROFILE_DATASETS = {
    "layer_y": "layer-bin centres (bins of layer_width = d/2 between the wall rows' extreme "
               "centre lines over the window) [m]",
    "layer_y_mean": "mass-weighted mean height of the grains in each bin (the v_x fit abscissa) [m]",
    "layer_v_x": "v_x per bin: window sum of m v_x over window sum of m [m/s]",
    "layer_z": "rattler-free coordination per bin: contacts of the non-rattlers over their number [-]",
    "layer_phi": "packing fraction per bin (disks clipped to the bin), window mean [-]",
    "layer_*_err": "standard error of layer_* from the bin's correlated frame series "
                   "(compare.stats.mean_error, delta method for the ratios; NaN if shorter than 20 tau)",
    "layer_*_neff": "effective sample count of that error [-]",
    "y_scaled": "(layer_y - y_center) / d, y_center the window mean of y_bottom + h/2 [-]",
    "v_x_scaled": "layer_v_x / v_wall, v_wall the top wall's speed (attr v_wall) [-]",
    "v_x_scaled_err": "layer_v_x_err / v_wall [-]",
    "y_cg_scaled": "(y - y_center) / d of the coarse-grained grid [-]",
    "frame_layer_mass": "(every shear frame, layer bin) grains' mass per bin [kg/m]",
    "frame_layer_momentum": "(every shear frame, layer bin) sum of m v_x per bin [kg/s]",
    "v_x_cg_scaled": "coarse-grained v_x / v_wall [-]",
}


def _profile_fit_defaults(reason: str) -> dict[str, Any]:
    """The wall-perturbation fit keys, NaN, with ``reason`` as every status (e.g. not steady)."""
    out: dict[str, Any] = {"z_profile_fit": {}, "vx_profile_fit": {},
                           "gamma_dot_center_profile": _NAN, "profile_fit_errors": reason}
    for k in ("xi_z", "xi_v", "gamma_dot_star_sinh"):
        out[k] = out[k + "_err"] = out[k + "_neff"] = _NAN
        out[k + "_status"] = reason
    return out


def _result_get(result, name, default=None):
    if result is None:
        return default
    if isinstance(result, dict):
        return result.get(name, default)
    return getattr(result, name, default)


def _measured_rate(out: dict[str, Any], scene, v_frames: float, h_sd: float) -> dict[str, Any]:
    """gamma_dot_measured = 2 v / <h> (bottom "counter") or v / <h> ("fixed") and gammadot* / it.

    v is the run's wall speed (EngineResult.wall_speed, else the frames' top wall v_x),
    <h> the steady mean h. Its error: h_mean_err, or where that is NaN (series too
    short) the window's standard deviation of the frames' h, a bound on the error of
    the mean (tau <= n); ``*_neff`` h_mean_neff. The ratio's error combines both
    (taken independent); its ``*_neff`` is gamma_dot_star_sinh_neff (the dominant error).
    """
    v = out.get("wall_speed", _NAN)
    if v is None or not math.isfinite(v):
        v = v_frames
    f = 2.0 if scene.walls.bottom == "counter" else 1.0
    h, he = out.get("h_mean", _NAN), out.get("h_mean_err", _NAN)
    if he is None or not math.isfinite(he):
        he = h_sd
    g = f * v / h if h and math.isfinite(h) else _NAN
    ge = abs(g) * he / h if math.isfinite(g) else _NAN
    gs, gse = out.get("gamma_dot_star_sinh", _NAN), out.get("gamma_dot_star_sinh_err", _NAN)
    r = gs / g if math.isfinite(g) and g != 0 else _NAN
    re = abs(r) * math.hypot(gse / gs, ge / g) if math.isfinite(r) and gs != 0 else _NAN
    return {"gamma_dot_measured": g, "gamma_dot_measured_err": ge,
            "gamma_dot_measured_neff": out.get("h_mean_neff", _NAN),
            "gamma_dot_star_ratio": r, "gamma_dot_star_ratio_err": re,
            "gamma_dot_star_ratio_neff": out.get("gamma_dot_star_sinh_neff", _NAN)}


def summarize(traj_path: str | Path, scene, result, engine: str,
              settings: AnalysisSettings | None = None) -> dict[str, Any]:
    """Analyse the shear stage of a trajectory and return the summary dict.

    Writes the steady-state profiles into ``/profiles`` of the trajectory.

    Args:
        traj_path (str | Path): ``trajectory.h5`` of the run.
        scene: the run's :class:`xval.scene.Scene`.
        result: the engine's :class:`xval.engine_api.EngineResult` (or a dict of its fields).
        engine (str): engine name.
        settings (AnalysisSettings | None): analysis knobs.

    Returns:
        dict: every key of docs/spec/interfaces.md's summary table plus extras
        (errors, a_c, frame counts, the force-bearing threshold, ...).
    """
    traj_path = Path(traj_path)
    with open_trajectory(traj_path, allow_incomplete=True) as traj:
        complete = traj.complete
        file_hash = traj.scene_hash
        an = ShearAnalysis(traj, scene, settings, wall_speed=_result_get(result, "wall_speed")).run()
        n_frames_total = len(an._frame_index)
    s = an.summary
    write_profiles(traj_path, an.profiles, an._profile_attrs)
    out: dict[str, Any] = {
        "engine": engine,
        "scene": scene.name,
        "scene_hash": scene.scene_hash(),
        "engine_hash": scene.engine_hash(engine),
        "sample_hash": scene.sample_hash(),
        "physics_hash": scene.physics_hash(),
        "version": dict(_result_get(result, "versions", {}) or {}),
        "n_particles": int(scene.particles.n),
        "d_nominal": scene.d,
        "strain": _result_get(result, "strain", _NAN),
        "steps": _result_get(result, "steps", 0),
        "wall_time_s": _result_get(result, "wall_time_s", _NAN),
        "compression_time_s": _result_get(result, "compression_time_s", _NAN),
        "h0": _result_get(result, "h0", _NAN),
        "wall_speed": _result_get(result, "wall_speed", _NAN),
        "max_overlap": _result_get(result, "max_overlap", _NAN),
        "mean_overlap": _result_get(result, "mean_overlap", _NAN),
        "overlap_sampling": _result_get(result, "overlap_sampling", ""),
        "solver": dict(_result_get(result, "solver", {}) or {}),
        "engine_physics": dict(_result_get(result, "engine_physics", {}) or {}),
        "not_honoured": list(_result_get(result, "not_honoured", []) or []),
    }
    sd = s.to_dict()
    out.update(sd)
    out["steady_from"] = s.steady_from if math.isfinite(s.steady_from) else _NAN
    hw = an.frame_series["h"][an._win] if s.steady else np.zeros(0)
    h_sd = float(np.std(hw, ddof=1)) if len(hw) > 1 else _NAN
    out.update(_measured_rate(out, scene, an._profile_attrs.get("v_wall", _NAN), h_sd))
    out["n_frames_shear"] = n_frames_total
    out["trajectory_complete"] = complete
    out["trajectory_scene_hash_match"] = file_hash == out["scene_hash"]
    out["force_bearing_rule"] = (f"active and f_n > {an.settings.force_fraction:g} * mean f_n "
                                 "of the frame's active contacts with f_n > 0")
    out["central_band_margin_d"] = an.settings.band_margin
    out["cg_width"] = an.width
    missing = [k for k in SUMMARY_KEYS if k not in out]
    if missing:  # programming error, never expected
        raise RuntimeError(f"summarize: keys missing {missing}")
    return out
