"""What xval run prints at the end: the headline values, and for an unsteady run what to do."""
from xval.runner import summary_line


def test_steady_run_prints_one_line():
    s = {"engine": "nscd", "mu": 0.28, "mu_err": 0.004, "phi": 0.80, "phi_err": None, "z_window": 3.2,
         "z_window_err": 0.01, "I_center": 0.02, "I_center_err": 0.001, "wall_time_s": 12.0, "steady": True,
         "strain": 6.0}
    line = summary_line(s)
    assert "\n" not in line and "z_window = 3.2" in line and "mu = 0.28" in line


def test_unsteady_run_names_the_strain_that_should_make_it_steady():
    s = {"engine": "lammps", "mu": None, "wall_time_s": 40.0, "steady": False, "strain": 2.0}
    out = summary_line(s).splitlines()
    assert len(out) == 2 and out[1].startswith("lammps: not steady at strain 2")
    assert "--resume --set run.strain=4" in out[1]
