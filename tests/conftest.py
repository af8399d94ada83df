"""Shared fixtures: scene factories (in the spirit of hoomd's conftest)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

# no compression store unless a test names one: runs through the CLI would otherwise
# share the per-user cache (xval.compression_store) with each other and with the user
os.environ.setdefault("XVAL_COMPRESSION_CACHE", "off")

ROOT = Path(__file__).resolve().parents[1]
INPUTS = ROOT / "inputs"

BASE_SCENE = """
[scene]
name = "t"
seed = 3
[particles]
n = 60
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 12
height = 12
[loading]
pressure = 1e4
inertial_number = 0.01
[run]
strain = 0.2
"""


@pytest.fixture
def scene_text():
    """The text of a small valid scene."""
    return BASE_SCENE


@pytest.fixture
def make_scene():
    """Factory: a validated small scene with ``--set``-style overrides."""
    from xval.scene import scene_from_toml

    def make(*overrides: str, text: str = BASE_SCENE):
        return scene_from_toml(text, list(overrides))
    return make
