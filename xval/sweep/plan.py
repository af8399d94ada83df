"""The sweep definition: read and validate a sweep file and plan every run (nothing is written)."""
from __future__ import annotations

import hashlib
import itertools
import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..engine_api import RunOptions
from ..engines import MD_ENGINES, NAMES
from ..runner import BadInput, NotAvailable, check_engine
from ..scene import (Scene, SceneError, _merge_overrides, _toml_value, did_you_mean, implausible, parameter_docs,
                     read_toml_file, scene_from_dict, toml_key_lines)

__all__ = ["SweepError", "Axis", "RunSpec", "Sweep", "load_sweep", "FORMAT", "FORBIDDEN_AXIS_KEYS"]

FORMAT = "xval-sweep/1"
#: keys no axis may vary (the name labels every run; seeds come from the replicas)
FORBIDDEN_AXIS_KEYS = ("scene.name", "scene.seed")

_TOP_KEYS = {"sweep", "base", "engine", "axis"}
_SWEEP_KEYS = {"name", "base", "engines", "replicas", "seeds", "set"}
_ENGINE_KEYS = {"mpi"}
_AXIS_KEYS = {"key", "values", "zip"}


class SweepError(SceneError):
    """A sweep that cannot be run: one line naming the file, key and reason (exit 2).

    A SceneError, so that every caller maps it to exit 2 as it does a bad scene."""


def _bad(msg: str) -> SweepError:
    return SweepError(msg)


# --------------------------------------------------------------------------
# the sweep definition
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Axis:
    """One ``[[axis]]``: a dotted scene key and its values."""
    key: str
    values: tuple
    zip: str | None = None

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    def applies_to(self, engine: str) -> bool:
        """[nscd] keys reach only nscd, [md] keys only the MD engines, the rest every engine."""
        if self.section == "nscd":
            return engine == "nscd"
        if self.section == "md":
            return engine in MD_ENGINES
        return True


@dataclass
class RunSpec:
    """One planned run: where it goes, its scene and hashes, and its state."""
    engine: str
    point: str
    replica: str
    seed: int
    settings: dict[str, Any]
    scene: Scene
    mpi: int
    cores: int
    state: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.engine}/{self.point}/{self.replica}"

    def hashes(self) -> dict[str, str]:
        s = self.scene
        return {"scene_hash": s.scene_hash(), "sample_hash": s.sample_hash(),
                "physics_hash": s.physics_hash(), "engine_hash": s.engine_hash(self.engine)}


@dataclass
class Sweep:
    """A validated sweep file: the runs it plans, and its fingerprint."""
    path: Path
    name: str
    text: str
    base: dict
    engines: list[str]
    engine_options: dict[str, dict]
    axes: list[Axis]
    seeds: list[int]
    runs: list[RunSpec]
    fingerprint: str
    #: implausible but accepted values of the planned scenes, one line each (xval.scene.PLAUSIBLE)
    warnings: list[str] = field(default_factory=list)


def _read_sweep_toml(path: Path) -> tuple[str, dict]:
    return read_toml_file(path, "sweep file", SweepError)


def _scalar(v) -> bool:
    return isinstance(v, (bool, int, float, str))


def _apply(data: dict, pairs: list[tuple[str, Any]]) -> dict:
    """``data`` with dotted-key values applied as ``--set`` would (either/or pairs kept consistent)."""
    return _merge_overrides(data, [f"{k}={_toml_value(v)}" for k, v in pairs])


def load_sweep(path: str | Path, overrides: list[str] = (), workers: int | None = None) -> Sweep:
    """Read and validate a sweep file and plan every run; nothing is written.

    Args:
        path: the sweep file (TOML).
        overrides: ``--set KEY=VALUE`` items applied to the base scene (before the axes).
        workers: cores of the local pool [-]; a job needing more is refused (None: no check).

    Returns:
        Sweep: the plan.

    Raises:
        SweepError: one line naming the file (and the line of the key where it is written there),
            the key and the reason (exit 2).
        xval.runner.NotAvailable: an engine of the sweep is not installed.
    """
    path = Path(path)
    text, doc = _read_sweep_toml(path)
    try:
        return _load_sweep(path, text, doc, overrides, workers)
    except SweepError as e:
        raise SweepError(_locate(str(e), str(path), text, doc)) from None


def _locate(msg: str, where: str, text: str, doc: dict) -> str:
    """``where: key: reason`` -> ``where:line: key: reason`` where the key is written in the file."""
    if not msg.startswith(where + ": "):
        return msg
    rest = msg[len(where) + 2:]
    lines = toml_key_lines(text)
    head = rest.split(":", 1)[0]
    words = head.split()
    key = None
    m = re.match(r"unknown table or key '([^']+)'", rest)
    if m:
        key = m.group(1)
    elif len(words) == 1 and words[0].split(".")[0] in ("sweep", "engine", "base"):
        key = words[0]
    elif len(words) == 2 and words[0] == "axis":
        if words[1].isdigit():
            key = f"axis.{int(words[1]) - 1}"
        else:
            axes = doc.get("axis") if isinstance(doc.get("axis"), list) else []
            idx = [i for i, a in enumerate(axes) if isinstance(a, dict) and a.get("key") == words[1]]
            if idx:
                sub = rest[len(head) + 1:].strip().split(":", 1)[0]
                sub = "values" if sub.startswith("value") else sub
                key = f"axis.{idx[-1]}.{sub}" if sub in ("values", "zip") else f"axis.{idx[-1]}.key"
    elif len(words) == 2 and words[0] == "set":
        key = "sweep.set"
    elif len(words) == 2 and words[0] == "run":  # a run's scene: the axis or set that gives the key
        scene_key = rest[len(head) + 1:].strip().split(":", 1)[0]
        axes = doc.get("axis") if isinstance(doc.get("axis"), list) else []
        idx = [i for i, a in enumerate(axes) if isinstance(a, dict) and a.get("key") == scene_key]
        sets = (doc.get("sweep") or {}).get("set") or []
        if idx:
            key = f"axis.{idx[-1]}.values"
        elif any(isinstance(x, str) and x.split("=")[0].strip() == scene_key for x in sets):
            key = "sweep.set"
    elif head == "base scene":
        key = "sweep.base" if "sweep.base" in lines else "base"
    line = None
    while key and line is None:
        line = lines.get(key)
        key = key.rpartition(".")[0]
    return f"{where}:{line}: {rest}" if line else msg


def _load_sweep(path: Path, text: str, doc: dict, overrides, workers) -> Sweep:
    where = str(path)
    if "sweep" not in doc and "particles" in doc:
        raise _bad(f"{where}: a scene file, not a sweep file (no [sweep] table): "
                   "run it with xval run, or give it as sweep.base")
    for k in doc:
        if k not in _TOP_KEYS:
            raise _bad(f"{where}: unknown table or key {k!r}{did_you_mean(k, _TOP_KEYS)} "
                       f"(known: {', '.join(sorted(_TOP_KEYS))})")
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise _bad(f"{where}: missing [sweep] table")
    for k in sw:
        if k not in _SWEEP_KEYS:
            raise _bad(f"{where}: sweep.{k}: unknown key{did_you_mean(k, _SWEEP_KEYS, 'sweep.')} "
                       f"(known: {', '.join(sorted(_SWEEP_KEYS))})")
    name = sw.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _bad(f"{where}: sweep.name: expected a non-empty string")

    # ---- engines ------------------------------------------------------------
    engines = sw.get("engines")
    if not isinstance(engines, list) or not engines or not all(isinstance(e, str) for e in engines):
        raise _bad(f"{where}: sweep.engines: expected a non-empty list of engine names")
    for e in engines:
        if e not in NAMES:
            raise _bad(f"{where}: sweep.engines: unknown engine {e!r}{did_you_mean(e, NAMES)} "
                       f"(known: {', '.join(NAMES)})")
    if len(set(engines)) != len(engines):
        raise _bad(f"{where}: sweep.engines: an engine is listed twice")
    eopts_raw = doc.get("engine", {})
    if not isinstance(eopts_raw, dict):
        raise _bad(f"{where}: engine: expected tables [engine.<name>]")
    engine_options = {e: {"mpi": 1} for e in engines}
    for e, opts in eopts_raw.items():
        if e not in engines:
            raise _bad(f"{where}: engine.{e}: not an engine of this sweep (sweep.engines = {engines})")
        if not isinstance(opts, dict):
            raise _bad(f"{where}: engine.{e}: expected a table")
        for k, v in opts.items():
            if k not in _ENGINE_KEYS:
                raise _bad(f"{where}: engine.{e}.{k}: unknown key{did_you_mean(k, _ENGINE_KEYS, f'engine.{e}.')} "
                           f"(known: {', '.join(sorted(_ENGINE_KEYS))})")
        if "mpi" in opts:
            mpi = opts["mpi"]
            if isinstance(mpi, bool) or not isinstance(mpi, int) or mpi < 1:
                raise _bad(f"{where}: engine.{e}.mpi: expected an integer >= 1, got {mpi!r}")
            if e not in MD_ENGINES and mpi != 1:
                raise _bad(f"{where}: engine.{e}.mpi: only for the MD engines ({', '.join(MD_ENGINES)})")
            engine_options[e]["mpi"] = mpi

    # ---- base scene --------------------------------------------------------
    base_path = sw.get("base")
    inline = doc.get("base")
    if base_path is not None and inline is not None:
        raise _bad(f"{where}: sweep.base and a [base] table: give one base scene")
    if base_path is None and inline is None:
        raise _bad(f"{where}: sweep.base: missing (a scene file, or inline [base.<section>] tables)")
    if base_path is not None:
        if not isinstance(base_path, str):
            raise _bad(f"{where}: sweep.base: expected a path string")
        bp = (path.parent / base_path)
        try:
            base = tomllib.loads(bp.read_text())
        except FileNotFoundError:
            raise _bad(f"{where}: sweep.base: scene file {bp} not found") from None
        except IsADirectoryError:
            raise _bad(f"{where}: sweep.base: {bp} is a directory, not a scene file") from None
        except OSError as e:
            raise _bad(f"{where}: sweep.base: {bp}: cannot read ({e.strerror})") from None
        except UnicodeDecodeError:
            raise _bad(f"{where}: sweep.base: {bp}: not a text (UTF-8) scene file") from None
        except tomllib.TOMLDecodeError as e:
            raise _bad(f"{where}: sweep.base: {bp}: malformed TOML: {e}") from None
    else:
        if not isinstance(inline, dict):
            raise _bad(f"{where}: base: expected tables [base.<section>]")
        base = inline
    set_items = sw.get("set", [])
    if not isinstance(set_items, list) or not all(isinstance(s, str) for s in set_items):
        raise _bad(f"{where}: sweep.set: expected a list of \"KEY=VALUE\" strings")
    try:
        base = _merge_overrides(base, list(set_items) + list(overrides))
        base_scene = scene_from_dict(base)
    except SceneError as e:
        raise _bad(f"{where}: base scene: {e}") from None

    # ---- replicas ----------------------------------------------------------
    if "replicas" in sw and "seeds" in sw:
        raise _bad(f"{where}: sweep.seeds and sweep.replicas: give one")
    if "seeds" in sw:
        seeds = sw["seeds"]
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
            raise _bad(f"{where}: sweep.seeds: expected a non-empty list of integers >= 0")
        if len(set(seeds)) != len(seeds):
            raise _bad(f"{where}: sweep.seeds: a seed is listed twice")
    else:
        n = sw.get("replicas", 1)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _bad(f"{where}: sweep.replicas: expected an integer >= 1, got {n!r}")
        seeds = [base_scene.scene.seed + r for r in range(n)]

    # ---- axes --------------------------------------------------------------
    known_keys = parameter_docs()
    raw_axes = doc.get("axis", [])
    if not isinstance(raw_axes, list):
        raise _bad(f"{where}: axis: expected [[axis]] tables")
    axes: list[Axis] = []
    for i, a in enumerate(raw_axes):
        if not isinstance(a, dict):
            raise _bad(f"{where}: axis {i + 1}: expected a table")
        for k in a:
            if k not in _AXIS_KEYS:
                raise _bad(f"{where}: axis {i + 1}: unknown key {k!r}{did_you_mean(k, _AXIS_KEYS)} "
                           f"(known: {', '.join(sorted(_AXIS_KEYS))})")
        key = a.get("key")
        if not isinstance(key, str):
            raise _bad(f"{where}: axis {i + 1}: missing key = \"section.name\"")
        if key not in known_keys:
            raise _bad(f"{where}: axis {key}: unknown scene key{did_you_mean(key, known_keys)}")
        if key in FORBIDDEN_AXIS_KEYS:
            raise _bad(f"{where}: axis {key}: not allowed on an axis "
                       "(every run keeps the base scene's name; seeds come from sweep.replicas / sweep.seeds)")
        if any(x.key == key for x in axes):
            raise _bad(f"{where}: axis {key}: given twice")
        values = a.get("values")
        if not isinstance(values, list):
            raise _bad(f"{where}: axis {key}: values: expected a list")
        if not values:
            raise _bad(f"{where}: axis {key}: values: empty")
        if not all(_scalar(v) for v in values):
            raise _bad(f"{where}: axis {key}: values: expected numbers, strings or booleans")
        if len({json.dumps(v) for v in values}) != len(values):
            raise _bad(f"{where}: axis {key}: values: a value is listed twice")
        zp = a.get("zip")
        if zp is not None and (not isinstance(zp, str) or not zp):
            raise _bad(f"{where}: axis {key}: zip: expected a group name")
        ax = Axis(key, tuple(values), zp)
        if not any(ax.applies_to(e) for e in engines):
            raise _bad(f"{where}: axis {key}: an engine-only key that reaches no engine of this sweep "
                       f"({engines})")
        # each value alone on the base: a wrong type or range of this key names the axis
        # (an error of the combination is reported by the run that has it, below)
        for v in values:
            try:
                scene_from_dict(_apply(base, [(key, v)]))
            except SceneError as e:
                if str(e).startswith(f"{key}:"):
                    raise _bad(f"{where}: axis {key}: value {v!r}: {e}") from None
        axes.append(ax)
    for k in set_items + list(overrides):
        kk = k.split("=", 1)[0].strip()
        if any(x.key == kk for x in axes):
            raise _bad(f"{where}: set {kk}: the key is an axis of this sweep")
    groups: dict[str, list[Axis]] = {}
    for ax in axes:
        if ax.zip:
            groups.setdefault(ax.zip, []).append(ax)
    for g, members in groups.items():
        if len({len(m.values) for m in members}) != 1:
            raise _bad(f"{where}: zip group {g!r}: axes of unequal length "
                       + ", ".join(f"{m.key} ({len(m.values)})" for m in members))

    # ---- plan --------------------------------------------------------------
    labels = _labels(axes)
    runs: list[RunSpec] = []
    warnings: list[str] = []
    checked: set[tuple[str, str, int]] = set()
    for e in engines:
        mpi = engine_options[e]["mpi"]
        for ip, settings in enumerate(_points(axes, e)):
            point = _point_name(ip, settings, labels)
            for seed in seeds:
                pairs = list(settings.items()) + [("scene.seed", seed)]
                rid = f"{e}/{point}/seed{seed}"
                try:
                    scene = scene_from_dict(_apply(base, pairs))
                except SceneError as err:
                    raise _bad(f"{where}: run {rid}: {err}") from None
                cores = scene.nscd.threads if e == "nscd" else mpi
                key = (e, scene.scene_hash() + scene.engine_hash(e), mpi)
                if key not in checked:
                    checked.add(key)
                    refusals, warns = implausible(scene)
                    if refusals:
                        raise _bad(f"{where}: run {rid}: {refusals[0]}")
                    warnings.extend(w for w in warns if w not in warnings)
                    try:
                        check_engine(scene, e, RunOptions(mpi=mpi, quiet=True))
                    except SceneError as err:
                        raise _bad(f"{where}: run {rid}: {err}") from None
                    except BadInput as err:
                        raise _bad(f"{where}: run {rid}: {err}") from None
                    except NotAvailable as err:
                        raise NotAvailable(f"sweep {where}: {err}") from None
                if workers is not None and cores > workers:
                    raise _bad(f"{where}: run {rid} takes {cores} cores "
                               f"({'nscd.threads' if e == 'nscd' else 'mpi ranks'}), more than --workers {workers}")
                runs.append(RunSpec(e, point, f"seed{seed}", seed, dict(settings), scene, mpi, cores))
    fingerprint = _hash({
        "format": FORMAT, "base": base_scene.to_dict(), "engines": engines,
        "engine_options": engine_options, "seeds": seeds,
        "axes": [{"key": a.key, "values": list(a.values), "zip": a.zip} for a in axes]})
    return Sweep(path=path, name=name, text=text, base=base, engines=engines,
                 engine_options=engine_options, axes=axes, seeds=list(seeds), runs=runs,
                 fingerprint=fingerprint, warnings=warnings)


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def _labels(axes: list[Axis]) -> dict[str, str]:
    """Short axis labels for point names: the key's last part, the full key where ambiguous."""
    last = [a.key.split(".")[1] for a in axes]
    return {a.key: (n if last.count(n) == 1 else a.key) for a, n in zip(axes, last)}


def _points(axes: list[Axis], engine: str) -> list[dict[str, Any]]:
    """The settings of every point for ``engine``: the product of the factors (single axes
    and zip groups) restricted to the axes that reach this engine, duplicates dropped."""
    factors: list[list[tuple[tuple[str, Any], ...]]] = []
    seen_groups: set[str] = set()
    for ax in axes:
        if ax.zip:
            if ax.zip in seen_groups:
                continue
            seen_groups.add(ax.zip)
            members = [a for a in axes if a.zip == ax.zip and a.applies_to(engine)]
            if not members:
                continue
            entries = [tuple((m.key, m.values[i]) for m in members) for i in range(len(members[0].values))]
        elif ax.applies_to(engine):
            entries = [((ax.key, v),) for v in ax.values]
        else:
            continue
        uniq = list(dict.fromkeys(json.dumps(en) for en in entries))
        factors.append([tuple(tuple(p) for p in json.loads(u)) for u in uniq])
    points = []
    for combo in itertools.product(*factors):
        points.append({k: v for entry in combo for k, v in entry})
    return points


def _fmt_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _point_name(i: int, settings: dict, labels: dict) -> str:
    """``p000_inertial_number-0.005_stiffness-1000``: the index keeps it unique, the slug readable."""
    slug = "_".join(f"{labels[k]}-{_fmt_value(v)}" for k, v in settings.items())
    slug = re.sub(r"[^A-Za-z0-9._+-]", "_", slug)[:80]
    return f"p{i:03d}" + (f"_{slug}" if slug else "")
