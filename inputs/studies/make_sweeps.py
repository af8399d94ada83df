"""Writes inputs/studies/<study>_<scale>.toml (the sweeps of xval study): .venv/bin/python inputs/studies/make_sweeps.py

Each file is validated by xval.sweep.load_sweep as it is written (the NSCD Verlet distance is raised
where the walls would move more than d_ver / 4 per step). The files are the record; rerun this after
changing a base scene of inputs/ or a scale here, and review the diff.
"""
import math, json, sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from xval.scene import load_scene, _merge_overrides, scene_from_dict, _toml_value
import tomllib
from xval.sample import grid_capacity

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "studies"
OUT.mkdir(exist_ok=True)

def min_height(base, n, L, extra=()):
    data = tomllib.loads((ROOT / base).read_text())
    h = 2.0
    while True:
        sets = [f"particles.n={n}", f"geometry.length={L}", f"geometry.height={h:.1f}", *extra]
        d = _merge_overrides(data, sets)
        try:
            s = scene_from_dict(d)
        except Exception as e:
            if "placement grid" in str(e) or "height" in str(e):
                h += 0.1
                continue
            raise
        return round(h + 1.4, 1)   # one grid pitch of margin

def n_for(h_d, L_d, phi=0.80):
    # mean disk area = pi/4 d_min d_max = 0.698 d^2 (uniform-by-area sizes): h = n 0.698 / (phi L)
    return int(round(h_d * L_d * phi / 0.698))

def fmt(v):
    return json.dumps(v) if not isinstance(v, float) else repr(v)

def write(name, scale, header, base, engines, sets, axes, replicas=1, mpi=None, inline=None):
    lines = [f"# {l}" if l else "#" for l in header.strip().splitlines()]
    lines += ["[sweep]", f'name = "{name}_{scale}"']
    if inline is None:
        lines.append(f'base = "../{base}"')
    lines += [f"engines = {json.dumps(engines)}", f"replicas = {replicas}",
              "set = [" + ", ".join(json.dumps(s) for s in sets) + "]", ""]
    if inline is not None:
        data = tomllib.loads((ROOT / base).read_text())
        for k, v in inline.items():
            sec, key = k.split(".")
            data[sec][key] = v
        data["scene"]["name"] = name
        lines.append(f"# the base: inputs/{base} with " + ", ".join(f"{k} = {v}" for k, v in inline.items())
                     + " (inline, so that every zipped axis value is valid on it alone)")
        for sec, tab in data.items():
            lines.append(f"[base.{sec}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in tab.items()]
        lines.append("")
    if mpi:
        lines += ["[engine.lammps]", f"mpi = {mpi}", ""]
    for a in axes:
        lines += ["[[axis]]", f'key = "{a["key"]}"', "values = [" + ", ".join(fmt(v) for v in a["values"]) + "]"]
        if a.get("zip"):
            lines.append(f'zip = "{a["zip"]}"')
        lines.append("")
    path = OUT / f"{name}_{scale}.toml"
    if scale != "full" and "lammps" in engines and not any(x.startswith("compression.max_wall_speed") for x in sets):
        header += ("\ncompression.max_wall_speed = 1 m/s (the scene's 0.2 m/s): an MD compression from the loose "
                   "box takes seconds of simulated time, most of an MD run's cost at this scale.")
        sets = list(sets) + ["compression.max_wall_speed=1.0"]
        return write(name, scale, header, base, engines, sets, axes, replicas, mpi, inline)
    path.write_text("\n".join(lines))
    from xval import sweep as sw
    try:
        sw.load_sweep(path, workers=None)
    except sw.SweepError as e:
        if "d_ver" not in str(e):
            raise
        need = float(str(e).split("moves the walls ")[1].split(" d per step")[0]) * 4
        dv = math.ceil(need / 0.05 - 1e-9) * 0.05
        old = [x for x in sets if x.startswith("nscd.verlet_distance")]
        if old:
            assert dv > float(old[0].split("=")[1])
            sets = [x for x in sets if not x.startswith("nscd.verlet_distance")]
            header = header.rsplit("\nnscd.verlet_distance", 1)[0]
        return write(name, scale, header + f"\nnscd.verlet_distance = {dv:.2f} d: the walls may move up to {need/4:.3g} d per step "
                     "(NSCD check: at most d_ver / 4).", base, engines,
                     list(sets) + [f"nscd.verlet_distance={dv:.2f}"], axes, replicas, mpi, inline)

# ---------------------------------------------------------------- thin films
def thin(scale, N, Ls, hs, strain, steady, engines, every, Rs):
    # N fixed, L from N and h (full), or L fixed and N from h (reduced / tiny)
    ns, heights, lengths = [], [], []
    for h, L in zip(hs, Ls):
        n = N if N else n_for(h, L)
        ns.append(n); lengths.append(L); heights.append(min_height("thin_films.toml", n, L))
    hdr = f"""Study thin_films, scale {scale} (docs/spec/method.md par. 7): mu, phi, z against h/d for two roughnesses
(R = 2/3 and 1/3, k = 2, two-row walls, fixed bottom, gamma_e = 0.5 1/s, Sigma = 3.5e4 Pa, I_e ~ 2e-3).
Target h/d = {hs} (h/d ~ 0.873 N / L at phi 0.8); N = {ns}, L/d = {lengths}; strain {strain}, statistics from {steady}.
Run it with: xval study thin_films --scale {scale} --out DIR   (or xval sweep THIS --out DIR)"""
    axes = [{"key": "walls.roughness_ratio", "values": Rs}]
    sets = [f"run.strain={strain}", f"run.steady_from={steady}", f"run.output_every={every}"]
    if len(set(ns)) > 1:
        axes.append({"key": "particles.n", "values": ns, "zip": "h"})
    if len(set(lengths)) > 1:
        axes.append({"key": "geometry.length", "values": lengths, "zip": "h"})
    axes.append({"key": "geometry.height", "values": heights, "zip": "h"})
    inline = {"particles.n": min(ns), "geometry.length": max(lengths), "geometry.height": max(heights)}
    write("thin_films", scale, hdr, "thin_films.toml", engines, sets, axes, inline=inline)

R3 = [0.6666666666666666, 0.3333333333333333]
full_h = [4, 6, 8, 10, 14]
thin("full", 1000, [round(0.873 * 1000 / h, 1) for h in full_h], full_h, 60.0, 35.0, ["nscd", "lammps"], 0.02, R3)
thin("reduced", None, [30] * 4, [4, 6, 8, 12], 10.0, 4.0, ["nscd"], 0.02, R3)
thin("tiny", None, [12] * 2, [4, 8], 0.3, 0.1, ["nscd"], 0.01, R3)
thin("classroom", None, [20] * 3, [4, 8, 12], 6.0, 2.0, ["nscd"], 0.02, [0.6666666666666666])

# ---------------------------------------------------------------- tiny periodic
def tiny_periodic(scale, rates, strain, steady, engines, every):
    hdr = f"""Study tiny_periodic, scale {scale} (docs/spec/method.md par. 7): the 40-disk periodic cell (h ~ 4 d, L = 10 d,
R = 2/3, k = 2, two-row walls, fixed bottom, Sigma = 3.5e4 Pa) at gamma_e = {rates} 1/s; strain {strain},
statistics from {steady}: the period of the blocking events (force columns) against 1/gamma_e."""
    write("tiny_periodic", scale, hdr, "tiny_periodic.toml", engines,
          [f"run.strain={strain}", f"run.steady_from={steady}", f"run.output_every={every}"],
          [{"key": "loading.shear_rate", "values": rates}])

tiny_periodic("full", [0.25, 0.5, 1.0, 2.0, 4.0], 60.0, 10.0, ["nscd", "lammps"], 0.02)
tiny_periodic("reduced", [0.5, 1.0, 2.0, 4.0], 30.0, 5.0, ["nscd"], 0.02)
tiny_periodic("tiny", [2.0, 4.0], 0.3, 0.1, ["nscd"], 0.02)
tiny_periodic("classroom", [2.0, 4.0], 20.0, 4.0, ["nscd"], 0.02)

# ---------------------------------------------------------------- roughness
def rough_geom(base, N, L):
    if N is None:   # full size: the scene's own n and L; the loose box a little taller (R = 0.65 disks)
        data = tomllib.loads((ROOT / base).read_text())
        return [f"geometry.height={round(data['geometry']['height'] + 3.0, 1)}"]
    # the box for the largest wall disks of the study (R = 0.65): min_height at the base's R plus margin
    return [f"particles.n={N}", f"geometry.length={L}", f"geometry.height={min_height(base, N, L) + 1.4}"]

Rs = [0.25, 0.35, 0.45, 0.55, 0.65]
def transition(scale, N, L, Rv, strain, every, engines):
    hdr = f"""Study roughness_transition, scale {scale} (docs/spec/method.md par. 7): the start of shear from rest,
counter-moving single-row walls, k = 1.7, R = {Rv}, gamma_e = 3 1/s, Sigma = 6e4 Pa (I_e ~ 0.01), strain {strain},
frames every {every} strain; N = {N or 6000}, L = {L or 110} d (h ~ {0.873 * (N or 6000) / (L or 110):.0f} d)."""
    write("roughness_transition", scale, hdr, "roughness_transition.toml", engines,
          rough_geom("roughness_transition.toml", N, L) + [f"run.strain={strain}", f"run.output_every={every}",
                                                           "run.steady_from=0.5" if strain > 1 else f"run.steady_from={strain/3:.3g}"],
          [{"key": "walls.roughness_ratio", "values": Rv}])

transition("full", None, None, Rs, 1.5, 0.0036, ["nscd", "lammps"])
transition("reduced", 500, 22, Rs, 1.5, 0.006, ["nscd", "lammps"])
transition("tiny", 60, 10, [0.3, 0.6], 0.3, 0.01, ["nscd", "lammps"])
transition("classroom", 200, 15, [0.25, 0.45, 0.65], 1.5, 0.006, ["nscd"])

def rsweep(scale, N, L, Rv, ks, strain, steady, every, engines):
    hdr = f"""Study roughness_sweep, scale {scale} (docs/spec/method.md par. 7): steady shear between counter-moving single-row
walls at R = {Rv} and k = {ks} (roughness angle sin(delta_w) = k R / (1 + R)), gamma_e = 3 1/s, Sigma = 6e4 Pa;
strain {strain}, profiles and statistics from {steady}; N = {N or 6000}, L = {L or 110} d."""
    write("roughness_sweep", scale, hdr, "roughness_sweep.toml", engines,
          rough_geom("roughness_sweep.toml", N, L) + [f"run.strain={strain}", f"run.steady_from={steady}",
                                                      f"run.output_every={every}"],
          [{"key": "walls.roughness_ratio", "values": Rv}, {"key": "walls.spacing_factor", "values": ks}])

rsweep("full", None, None, Rs, [1.7, 1.85], 33.0, 30.0, 0.01, ["nscd", "lammps"])
rsweep("reduced", 500, 22, Rs, [1.7, 1.85], 8.0, 2.0, 0.02, ["nscd"])
rsweep("tiny", 60, 10, [0.3, 0.6], [1.7, 1.85], 0.3, 0.1, 0.01, ["nscd"])
rsweep("classroom", 200, 15, [0.25, 0.45, 0.65], [1.7], 6.0, 2.0, 0.02, ["nscd"])

def srate(scale, N, L, Is, strain, steady, every, engines):
    hdr = f"""Study shear_rate_sweep, scale {scale} (docs/spec/method.md par. 7): Sigma = 6e4 Pa fixed, I_e = {Is}
(gamma_e = I_e / (d sqrt(rho_s / Sigma))), delta_w = 0.4 rad, k = 1.7 (R = 0.30), counter-moving walls;
strain {strain}, statistics from {steady}; N = {N or 6000}, L = {L or 110} d."""
    write("shear_rate_sweep", scale, hdr, "shear_rate_sweep.toml", engines,
          rough_geom("shear_rate_sweep.toml", N, L) + [f"run.strain={strain}", f"run.steady_from={steady}",
                                                       f"run.output_every={every}"],
          [{"key": "loading.inertial_number", "values": Is}])

srate("full", None, None, [0.002, 0.003, 0.005, 0.01, 0.015, 0.02], 10.0, 3.0, 0.01, ["nscd", "lammps"])
srate("reduced", 500, 22, [0.002, 0.005, 0.01, 0.02], 6.0, 1.5, 0.02, ["nscd"])
srate("tiny", 60, 10, [0.005, 0.02], 0.3, 0.1, 0.01, ["nscd"])
srate("classroom", 300, 15, [0.005, 0.0075, 0.01, 0.02], 6.0, 1.5, 0.02, ["nscd"])

def psweep(scale, N, L, Ps, strain, steady, every, engines):
    hdr = f"""Study pressure_sweep, scale {scale} (docs/spec/method.md par. 7): gamma_e = 3 1/s fixed, Sigma = {Ps} Pa
(I_e = 0.0081 gamma_e sqrt(1e4 / Sigma)), delta_w = 0.44 rad, k = 1.7 (R = 0.33), counter-moving walls;
strain {strain}, statistics from {steady}; N = {N or 6000}, L = {L or 110} d."""
    write("pressure_sweep", scale, hdr, "pressure_sweep.toml", engines,
          rough_geom("pressure_sweep.toml", N, L) + [f"run.strain={strain}", f"run.steady_from={steady}",
                                                     f"run.output_every={every}"],
          [{"key": "loading.pressure", "values": Ps}])

psweep("full", None, None, [3.5e3, 1e4, 2e4, 4e4, 6e4, 9e4], 10.0, 3.0, 0.01, ["nscd", "lammps"])
psweep("reduced", 400, 20, [3.5e3, 1e4, 3e4, 9e4], 10.0, 1.5, 0.02, ["nscd", "lammps"])
psweep("tiny", 60, 10, [1e4, 4e4], 0.3, 0.1, 0.01, ["nscd", "lammps"])
psweep("classroom", 300, 15, [1e4, 3e4, 9e4], 6.0, 1.5, 0.02, ["nscd"])

def thick(scale, L, hs, strain, steady, every, engines, replicas=1, note=""):
    ns = [n_for(h, L) for h in hs]
    heights = [min_height("thickness.toml", n, L) for n in ns]
    hdr = f"""Study thickness, scale {scale} (docs/spec/method.md par. 7): gammadot*/gamma_e against h at fixed I_e = 0.01
(Sigma = 1e4 Pa), delta_w = 0.44 rad, k = 1.7, counter-moving walls, L = {L} d, target h/d = {hs}
(N = {ns}); strain {strain}, statistics from {steady}. xval study adds the wall-speed readjustment:
a pilot sweep (NSCD, the first part of the run) measures the gap after the transient, and the
production runs shear at gamma_e h_transient / h0 so that 2 v / h = gamma_e once the gap has dilated."""
    if note:
        hdr = note.strip() + "\n" + hdr
    write("thickness", scale, hdr, "thickness.toml", engines,
          [f"run.strain={strain}", f"run.steady_from={steady}", f"run.output_every={every}"],
          [{"key": "particles.n", "values": ns, "zip": "h"},
           {"key": "geometry.height", "values": heights, "zip": "h"}],
          inline={"particles.n": min(ns), "geometry.length": L, "geometry.height": max(heights)},
          replicas=replicas)

thick("full", 40, [50, 75, 100, 150], 10.0, 3.0, 0.01, ["nscd", "lammps"])
thick("reduced", 10, [12, 24, 48], 5.0, 1.5, 0.02, ["nscd", "lammps"])
thick("tiny", 8, [6, 12], 0.3, 0.1, 0.01, ["nscd"])
thick("classroom", 10, [12, 24], 5.0, 1.5, 0.02, ["nscd"])
# the thickness discrepancy of issue 28 (item 1): the reduced scene in paired samples, for xval decide
thick("decide", 10, [12, 24], 5.0, 1.5, 0.02, ["nscd", "lammps"], replicas=2, note="""
NOT a scale of xval study: the thickness discrepancy of issue 28 (item 1), decided. The reduced scene like for like
(restitution 0.1 in NSCD with activation "closed" and in LAMMPS; disc inertia in both) at h = 12 and 24 d in paired
samples (seeds 1, 2, ...: the same initial placement in both engines), for xval decide (h = 46 d left out: its
LAMMPS run alone costs 6 core-min, more than this shared machine gave in the session):
  nice -n 10 .venv/bin/xval decide inputs/studies/thickness_decide.toml --out DIR --budget 45 --workers 1
Unlike xval study there is no pilot: both engines shear at the target gamma_e set from h0 (the study's
readjustment moves it by 0.3-1 %), the same in both, so the pairs stay like for like.""")
print(sorted(p.name for p in OUT.iterdir()))
