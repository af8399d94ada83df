"""The engine registry: every engine xval knows, in one place.

Each entry names the engine (``xval run --engine NAME``, the ``engine`` of a
summary), the module that implements the engine API (``check``, ``run``,
``available``; docs/spec/interfaces.md), its family (``"nscd"``: rigid
contacts; ``"md"``: soft-contact molecular dynamics, the keys of a scene's
``[md]`` section reach it), its colour and one-letter label in reports. The
order of :data:`ENGINES` is the order everywhere: tables, figure legends, and
which engine of a pair is "a" (tested) and which "b" (reference).

Core module: it imports no engine until :func:`engine_module` is called.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

__all__ = ["Engine", "ENGINES", "NAMES", "MD_ENGINES", "ORDER", "COLOURS", "engine", "engine_module"]


@dataclass(frozen=True)
class Engine:
    """One engine of the registry."""
    name: str
    module: str
    family: str   # "nscd" | "md"
    colour: str   # report colour (hex)
    letter: str   # one-letter label in compact figure ticks


#: every engine, in report order
ENGINES: tuple[Engine, ...] = (
    Engine("nscd", "nscd.simulation", "nscd", "#1f77b4", "N"),
    Engine("lammps", "md_reference.lammps", "md", "#d62728", "L"),
    Engine("liggghts", "md_reference.liggghts", "md", "#2ca02c", "G"),
)

#: engine names in report order
NAMES: tuple[str, ...] = tuple(e.name for e in ENGINES)
#: the soft-contact MD engines (those the ``[md]`` scene keys and ``--mpi`` reach)
MD_ENGINES: tuple[str, ...] = tuple(e.name for e in ENGINES if e.family == "md")
#: name -> position in report order
ORDER: dict[str, int] = {e.name: i for i, e in enumerate(ENGINES)}
#: name -> report colour
COLOURS: dict[str, str] = {e.name: e.colour for e in ENGINES}

_BY_NAME = {e.name: e for e in ENGINES}


def engine(name: str) -> Engine | None:
    """The registry entry of ``name``; None for a name xval does not know."""
    return _BY_NAME.get(name)


def engine_module(name: str) -> ModuleType | None:
    """The module implementing engine ``name``; None when its package is not installed.

    Raises:
        KeyError: ``name`` is not in the registry (callers name the known engines).
        ModuleNotFoundError: a module the engine itself imports is missing (a broken install,
            not an absent engine).
    """
    path = _BY_NAME[name].module
    try:
        return importlib.import_module(path)
    except ModuleNotFoundError as e:
        if e.name and (e.name == path or path.startswith(e.name + ".")):
            return None
        raise
