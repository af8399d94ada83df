"""Scene -> LAMMPS commands (pure functions returning text): the system, the
walls, the series and contact computes, the compression and shear stages, and
the whole run as one readable script (``in.lammps``)."""
from __future__ import annotations

from ..mapping import (TYPE_BOTTOM, TYPE_GRAIN, TYPE_TOP, ProtocolTimings, SoftContactParameters,
                       float_text)
from ..protocol import top_offset

__all__ = ["ENGINE", "BOTTOM_MASS_FACTOR", "DATA_FILE", "INPUT_FILE", "LOG_FILE", "JOB_FILE",
           "RESULT_FILE", "ERROR_FILE", "pair_commands", "system_commands", "setup_script",
           "contact_computes", "contact_dump_command", "compression_script", "shear_script",
           "input_script"]

ENGINE = "lammps"

_f = float_text

#: bottom wall disks get this many times their disk mass: effectively infinite
#: (m_eff = grain mass to 1e-9), and, unlike ``fix freeze``, their force and
#: torque arrays stay readable (the grains' force on the bottom wall; the contact
#: torques that turn the pair virial's xy = sum l_x f_y into sum f_x l_y)
BOTTOM_MASS_FACTOR = 1e9

#: file names inside DIR
DATA_FILE, INPUT_FILE, LOG_FILE = "data.lammps", "in.lammps", "log.lammps"
JOB_FILE, RESULT_FILE, ERROR_FILE = "job.json", "result.json", "error.txt"
# CHECKPOINT_FILE (md_reference.common) names the current restart_<step>.lmp




def pair_commands(params: SoftContactParameters) -> str:
    """``pair_style granular`` and the per-type ``pair_coeff`` lines (grain-grain,
    grain-wall with wall friction; wall-wall pairs carry the grain law but are
    excluded from the neighbour list)."""
    if params.damping == "restitution":
        damp_arg, damp_kw = params.restitution_input, "coeff_restitution"
    else:
        damp_arg, damp_kw = params.eta_n0, "mass_velocity"
    lim = " limit_damping" if params.limit_damping else ""

    def coeff(types: str, mu: float) -> str:
        return (f"pair_coeff {types} hooke {_f(params.k_n)} {_f(damp_arg)} "
                f"tangential linear_history {_f(params.k_t)} {_f(params.tangential_damping_ratio)} "
                f"{_f(mu)} damping {damp_kw}{lim}")

    return "\n".join([
        "pair_style granular",
        coeff("* *", params.friction),
        coeff(f"{TYPE_GRAIN} {TYPE_BOTTOM}", params.wall_friction),
        coeff(f"{TYPE_GRAIN} {TYPE_TOP}", params.wall_friction),
        f"neigh_modify exclude type {TYPE_BOTTOM} {TYPE_BOTTOM} exclude type {TYPE_TOP} {TYPE_TOP} "
        f"exclude type {TYPE_BOTTOM} {TYPE_TOP}",
    ])


def system_commands(scene, params: SoftContactParameters, *, data_file: str = DATA_FILE,
                    restart_file: str | None = None) -> str:
    """The system without walls' fixes: units, 2D box and atoms (from the data file,
    or a restart file), groups grains / bottom / top, 2D masses, the contact law,
    the neighbour settings, the time step and the grains' integrator
    (``fix integ grains nve/sphere [disc]``)."""
    lines = [
        "units si", "dimension 2", "boundary p f p", "atom_style sphere",
        "atom_modify map array", "comm_modify vel yes",
    ]
    if restart_file:
        lines.append(f"read_restart {restart_file}")
    else:
        lines.append(f"read_data {data_file}")
    lines += [
        f"group grains type {TYPE_GRAIN}", f"group bottom type {TYPE_BOTTOM}",
        f"group top type {TYPE_TOP}",
        f"set type {TYPE_GRAIN} density/disc {_f(params.density)}",
        f"set type {TYPE_BOTTOM} density/disc {_f(params.density * BOTTOM_MASS_FACTOR)}",
        f"set type {TYPE_TOP} density/disc {_f(params.top_density)}",
        pair_commands(params),
        f"neighbor {_f(0.2 * scene.particles.d_min)} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {_f(params.dt)}",
        "fix integ grains nve/sphere" + (" disc" if params.inertia == "disc" else ""),
    ]
    return "\n".join(lines) + "\n"


def setup_script(scene, sample, params: SoftContactParameters, timings: ProtocolTimings, *,
                 data_file: str = DATA_FILE, restart_file: str | None = None,
                 series_file: str = "series.txt", strain_file: str = "invh.txt") -> str:
    """Commands that build the system (:func:`system_commands`) and its walls and outputs.

    Defines the wall fixes (``wall`` rigid top, ``load`` addforce; bottom force
    sum ``fb``), the variables h, vy, ke, sxx, syy, sxy and the two ``fix
    ave/time`` series files.
    """
    g = params.inertia_factor
    lines = [
        system_commands(scene, params, data_file=data_file, restart_file=restart_file).rstrip("\n"),
        "fix wall top rigid single force * off on off torque * off off off",
        f"variable fload equal {_f(-timings.compression_force_per_atom)}",
        "fix load top addforce 0.0 v_fload 0.0",
        "compute fb bottom reduce sum fx fy",
        "compute tq all property/atom tqz",
        "compute tqs all reduce sum c_tq",
        f"variable h equal f_wall[1][2]-{_f(top_offset(sample))}",
        "variable vy equal f_wall[1][5]",
        "compute ket grains ke",
        "compute om grains property/atom omegaz",
        f"variable erot_a atom {_f(0.5 * g)}*mass*radius*radius*c_om*c_om",
        "compute erot grains reduce sum v_erot_a",
        "variable ke equal c_ket+c_erot",
        "compute pv all pressure NULL pair",
        "variable sxx equal c_pv[1]*vol/(lx*v_h)",
        "variable syy equal c_pv[2]*vol/(lx*v_h)",
        "variable sxy equal (c_pv[4]*vol+c_tqs)/(lx*v_h)",
        "variable invh equal 1.0/v_h",
        contact_computes().rstrip("\n"),
        "compute img all property/atom ix",
    ]
    s = timings.series_every
    lines += [
        f"fix ser all ave/time {s} 1 {s} v_h v_vy f_load[1] f_load[2] c_fb[1] c_fb[2] v_ke "
        f"v_sxx v_syy v_sxy c_ket format \" %.17g\" file {series_file}",
        f"fix inv all ave/time 1 {s} {s} v_invh format \" %.17g\" file {strain_file}",
        "thermo_style custom step atoms ke v_h v_syy",
        f"thermo {max(timings.sample_every, 1000)}",
        # after thermo_style, which resets every thermo_modify setting
        "thermo_modify norm no flush yes lost error",
    ]
    return "\n".join(lines) + "\n"


def contact_computes() -> str:
    """Per-contact computes (touching pairs only, ``cutoff radius``): ``pid``
    (atom ids), ``pf`` (normal force on atom 1 (fx, fy), tangential force on
    atom 1 (p1, p2), branch x_1 - x_2 (p10, p11), normal force magnitude),
    ``pdist`` (centre distance, for the overlaps; no pair recomputation) and
    ``pfn`` (the normal force alone, for the window record's samples)."""
    return ("compute pid all property/local patom1 patom2 cutoff radius\n"
            "compute pf all pair/local fx fy p1 p2 p10 p11 force cutoff radius\n"
            "compute pdist all pair/local dist cutoff radius\n"
            "compute pfn all pair/local force cutoff radius\n")


def contact_dump_command(path: str) -> str:
    """``write_dump`` of the contact computes, full precision (read by
    :func:`md_reference.lammps.io.read_contacts`)."""
    return (f"write_dump all local {path} c_pid[1] c_pid[2] c_pf[1] c_pf[2] c_pf[3] c_pf[4] "
            "c_pf[5] c_pf[6] c_pf[7] modify format float %.17g")


def compression_script(timings: ProtocolTimings) -> str:
    """Commands of the compression stage: the viscous speed cap on the top wall,
    then 2D enforcement (last, after the rigid fix)."""
    return (f"fix drag top viscous {_f(timings.top_drag_per_atom)}\n"
            "fix e2d all enforce2d\n")


def shear_script(scene, v: float, timings: ProtocolTimings, resumed: bool = False) -> str:
    """Commands that start the shear stage at wall speed v [m/s]: drop the speed
    cap, load with Sigma, set the top wall's v_x = +v (fix rigid keeps it), and
    move the bottom wall at -v (counter) or keep it fixed."""
    lines = []
    if not resumed:
        lines += ["unfix drag", "unfix e2d"]
    lines.append(f"variable fload equal {_f(-timings.shear_force_per_atom)}")
    if not resumed:
        lines.append(f"velocity top set {_f(v)} NULL 0.0 units box")
    if scene.walls.bottom == "counter":
        if not resumed:
            lines.append(f"velocity bottom set {_f(-v)} 0.0 0.0 units box")
        lines.append(f"fix mv bottom move linear {_f(-v)} 0.0 0.0")
    lines.append("fix e2d all enforce2d")
    return "\n".join(lines) + "\n"


def input_script(scene, sample, params: SoftContactParameters, timings: ProtocolTimings,
                 v_placeholder: str = "${v}") -> str:
    """The whole run as one readable script (kept in DIR as in.lammps): setup,
    compression, shear. The driver issues the same commands in chunks; the
    run lengths and v are decided at run time (shown as comments/placeholders)."""
    sentinel = 1234567.25  # stands for v in the text; replaced by the placeholder
    shear = shear_script(scene, sentinel, timings).replace(_f(-sentinel), "-" + v_placeholder).replace(
        _f(sentinel), v_placeholder)
    return ("# xval LAMMPS pipeline: commands issued by md_reference.lammps.driver, in order\n"
            f"# scene {scene.name} scene_hash {scene.scene_hash()} engine_hash {scene.engine_hash(ENGINE)}\n"
            + setup_script(scene, sample, params, timings, series_file="series_0.txt",
                           strain_file="invh_0.txt")
            + "# ---- compression: run in windows of "
            f"{timings.settle_window} steps until h and KE settle\n"
            + compression_script(timings)
            + "# run <window> ... (repeated)\n"
            + "# ---- shear: v = wall_speed(h0)\n"
            + shear
            + "# run <chunk> ... until run.strain; write_dump local per frame\n")

