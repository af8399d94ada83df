"""Scene key nscd.warm_start: the NLGS of each step starts from the last step's
impulses (true, default) or from zero (false). Both converge to the same law
(tolerance 1e-3); the cold start needs more sweeps and gives other bits."""
import copy

import numpy as np
import pytest

from nscd import simulation as SIM
from nscd import solver as S
from nscd.kernels import layout as K
from tests.conftest import INPUTS
from xval.sample import make_sample
from xval.scene import SceneError, load_scene


@pytest.fixture(scope="module")
def sheared_packing():
    """A compressed 60-disk packing switched to shear and sheared a little."""
    sc = load_scene(INPUTS / "default_quick.toml", ["particles.n=60", "geometry.height=10"])
    s = SIM.build_system(sc)
    S.advance(s, 20000, stage=K.STAGE_COMPRESSION)
    h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    SIM._set_shear(s, sc, h0)
    S.advance(s, 200, stage=K.STAGE_SHEAR)
    return s


def _shear(s0, warm, steps=300):
    s = copy.deepcopy(s0)
    s.params.warm_start = warm
    s.ACC[:] = 0.0
    res = S.advance(s, steps, stage=K.STAGE_SHEAR)
    return s, S.solver_step_columns(res.solver_steps)


def test_cold_start_converges_to_the_same_law_with_more_sweeps(sheared_packing):
    sw, rw = _shear(sheared_packing, True)
    sc, rc = _shear(sheared_packing, False)
    d = 2.0 * float(np.mean(sheared_packing.rad))
    h = [s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1] for s in (sw, sc)]
    mw, mc = rw["sweeps"].mean(), rc["sweeps"].mean()
    print(f"\nsweeps per step: warm {mw:.1f}, cold {mc:.1f}; converged: warm "
          f"{rw['converged'].mean():.3f}, cold {rc['converged'].mean():.3f}; residual warm "
          f"{rw['residual'].mean():.2e}, cold {rc['residual'].mean():.2e}; "
          f"max |dx| {np.max(np.abs(sw.x - sc.x)) / d:.2e} d, dh {abs(h[0] - h[1]) / d:.2e} d")
    # both converge (the same tolerance; a rare step may end at the cap) to residuals alike
    assert rw["converged"].mean() >= 0.95 and rc["converged"].mean() >= 0.95
    assert rc["residual"].mean() < 2.0 * rw["residual"].mean()
    # other bits, the same flow: the gap within 5e-3 d after 300 steps (measured 9e-4 d)
    assert not np.array_equal(sw.x, sc.x)
    assert abs(h[0] - h[1]) < 5e-3 * d
    # the warm start saves sweeps (measured: 21.8 against 50.3 per step)
    assert mw < 0.8 * mc


def test_scene_key_reaches_the_engine():
    sc = load_scene(INPUTS / "default_quick.toml")
    assert sc.nscd.warm_start is True
    assert SIM.scene_params(sc, make_sample(sc)).warm_start is True
    off = load_scene(INPUTS / "default_quick.toml", ["nscd.warm_start=false"])
    p = SIM.scene_params(off, make_sample(off))
    assert p.warm_start is False
    P, IP = p.to_arrays(K.STAGE_SHEAR)
    assert IP[K.IP_WARM_START] == 0
    assert sc.engine_hash("nscd") != off.engine_hash("nscd")
    with pytest.raises(SceneError, match="nscd.warm_start: expected true or false"):
        load_scene(INPUTS / "default_quick.toml", ["nscd.warm_start=1"])
