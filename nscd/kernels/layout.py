"""Indices of the flat parameter and state arrays passed to the kernels.

Config objects are flattened to float64 / int64 arrays at the kernel boundary
(docs/spec/style.md); these module constants are compile-time constants for numba.
"""

# ---- float parameters P ------------------------------------------------
P_DT = 0              # time step [s]
P_THETA = 1           # theta of the scheme [-]
P_TOL = 2             # NLGS tolerance on the relative impulse change [-]
P_DVER = 3            # detection distance [m]
P_MU_GG = 4           # grain-grain friction [-]
P_MU_GW = 5           # grain-wall friction [-]
P_E = 6               # Newton restitution [-]
P_TOP_INV_MASS = 7    # 1 / M_w of the top wall (0: kinematic) [m/kg]
P_TOP_FY = 8          # external force on the top wall along y [N/m]
P_VCAP = 9            # cap on the top wall's downward free velocity [m/s]
P_GX = 10             # gravity x [m/s^2]
P_GY = 11             # gravity y [m/s^2]
P_L = 12              # period in x [m]
P_H_REF = 13          # h at zero wall shifts [m]
P_STRAIN_FACTOR = 14  # 2 (counter-moving bottom) or 1 (fixed bottom) [-]
P_VWALL = 15          # top wall x speed entering the strain [m/s]
P_OVERLAP_LIMIT = 16  # interpenetration that stops the run [m]
P_VEL_LIMIT = 17      # speed that stops the run [m/s]
P_STRAIN_STOP = 18    # stage 1: return once the strain reaches this [-]
P_SETTLE_TOL = 19     # stage 0: settle tolerance [1/s and -]
P_SETTLE_SCALE = 20   # stage 0: KE scale / h^2, xval.settle.settle_ke_scale(h=1) [J/m^3]
P_MAX_TIME = 21       # stage 0: longest compression [s]
P_RELAX = 22          # over-relaxation of the NLGS update [-]
N_P = 23

# ---- int parameters IP -------------------------------------------------
IP_ITER_MIN = 0
IP_ITER_MAX = 1
IP_ACTIVATION = 2     # 0 gap-aware, 1 closed (source)
IP_REBUILD = 3        # 0 adaptive, 1 fixed interval
IP_N_VER = 4
IP_SERIES_EVERY = 5
IP_STAGE = 6          # 0 compression, 1 shear, 2 plain (tests: just advance)
IP_SETTLE_STEPS = 7   # consecutive settled steps that end compression
IP_SWEEP_ORDER = 8    # 0 list order, 1 reversed, 2 alternating
IP_PARALLEL = 9       # 0 serial sweep (reference), k >= 1 threaded block sweep in k x-slabs
N_IP = 10

ACT_GAP, ACT_CLOSED = 0, 1
STAGE_COMPRESSION, STAGE_SHEAR, STAGE_PLAIN = 0, 1, 2

# ---- int state IS --------------------------------------------------------
IS_STEP = 0           # global step counter
IS_NC = 1             # candidates in the list
IS_SINCE = 2          # steps since the last rebuild
IS_REBUILDS = 3
IS_SETTLE = 4         # consecutive settled steps
IS_NEED_BUILD = 5     # 1: build the list before the next step
IS_STAGE_STEPS = 6    # steps of the current stage
N_IS = 7

# ---- float state FS ------------------------------------------------------
FS_TIME = 0
FS_STRAIN = 1
FS_STAGE_TIME = 2
N_FS = 3

# ---- accumulators ACC (per stage) --------------------------------------
A_STEPS = 0
A_SWEEPS = 1
A_SWEEPS_MAX = 2
A_CAP = 3             # steps that ended at iter_max unconverged
A_RES = 4
A_RES_MAX = 5
A_ITER = 6            # iterated contacts summed over steps
A_ACTIVE = 7          # contacts with r_n > 0 summed over steps
A_OV_MAX = 8          # [m]
A_OV_SUM = 9          # [m]
A_OV_COUNT = 10
A_CAND = 11           # candidates summed over steps
A_UPDATES = 12        # local solves summed
A_CRIT = 13           # final criterion summed
N_ACC = 14

# ---- per-step statistics ST ------------------------------------------
ST_SWEEPS = 0
ST_CONVERGED = 1
ST_CRIT = 2
ST_RES = 3
ST_NITER = 4
ST_NACTIVE = 5
ST_OV_MAX = 6
ST_OV_SUM = 7
ST_OV_COUNT = 8
ST_QNORM = 9
ST_ADDED = 10         # gap-rule candidates added by the verification pass
N_ST = 11

# ---- series columns ----------------------------------------------------
S_STAGE, S_STRAIN, S_H, S_TOP_Y, S_TOP_VY = 0, 1, 2, 3, 4
S_WFT_X, S_WFT_Y, S_WFB_X, S_WFB_Y = 5, 6, 7, 8
S_KE, S_SXX, S_SYY, S_SXY, S_TIME = 9, 10, 11, 12, 13
N_S = 14

# ---- return codes of advance --------------------------------------------
RC_NSTEPS = 0         # did all the steps asked
RC_STOP = 1           # stage 1 reached the strain stop
RC_SETTLED = 2        # stage 0 settled (or reached max_time)
RC_GROW = 3           # list capacity too small: grow and call again
RC_NAN = 4
RC_RUNAWAY = 5
RC_OVERLAP = 6
RC_NEIGHBOURS = 7     # a grain has more candidates than MAX_NEIGHBOURS

# ---- appended: super-lists (fixed-interval mode) ------------------------
P_DSUPER = N_P        # super-list distance d_super [m] (> d_ver)
N_P = P_DSUPER + 1
IP_N_SUPER = N_IP     # steps between super-list builds (fixed mode; 0: no super-lists)
N_IP = IP_N_SUPER + 1
IS_NS = N_IS          # pairs in the super-list
IS_SINCE_SUPER = N_IS + 1   # steps since the last super-list build
IS_NEED_SUPER = N_IS + 2    # 1: build the super-list at the next list build
IS_SUPER_BUILDS = N_IS + 3  # super-list builds so far
N_IS = IS_SUPER_BUILDS + 1
RC_GROW_SUPER = 8     # super-list capacity too small: grow to info[3] and call again

# ---- appended: Aitken extrapolation of the NLGS iterates (kernels/accel.py) ----
IP_EXTRAP_EVERY = N_IP  # extrapolate every k sweeps (0: off)
N_IP = IP_EXTRAP_EVERY + 1
IP_PAR_MIN = N_IP     # fewest iterated contacts of a step for the threaded sweep
N_IP = IP_PAR_MIN + 1
ST_EXTRAP = N_ST      # extrapolations of the step
N_ST = ST_EXTRAP + 1

# ---- per-step solver record SS (one row per step, advance's `sst`) -------
SS_STEP = 0           # global step after the step [-]
SS_TIME = 1           # time after the step [s]
SS_SWEEPS = 2         # NLGS sweeps [-]
SS_CONVERGED = 3      # 1 converged, 0 ended at iter_max [-]
SS_CRIT = 4           # final criterion [-]
SS_RES = 5            # natural-map residual / |q| [-]
SS_NITER = 6          # iterated contacts [-]
SS_NACTIVE = 7        # contacts with r_n > 0 (force-carrying) [-]
SS_CAND = 8           # list candidates [-]
SS_OV_MAX = 9         # largest overlap, mid-step configuration [m]
SS_ADDED = 10         # candidates added by the verification pass [-]
N_SS = 11

# ---- appended: extrapolation counts ----------------------------------------
A_EXTRAP = N_ACC      # Aitken extrapolations summed over steps
N_ACC = A_EXTRAP + 1
SS_EXTRAP = N_SS      # Aitken extrapolations of the step [-]
N_SS = SS_EXTRAP + 1

# ---- appended: warm start -------------------------------------------------
IP_WARM_START = N_IP  # 1: start each step's NLGS from the last impulses; 0: from zero
N_IP = IP_WARM_START + 1

# ---- appended: window pairs (the coordination measured alike, xval.trajectory) --
P_TRACK_FROM = N_P    # stage 1: record the active pairs of the steps whose strain exceeds this [-]
N_P = P_TRACK_FROM + 1
RC_GROW_WINDOW = 9    # window-pair buffer too small: grow to info[3] and call again

# ---- appended: energy balance (docs/spec/method.md §3's theta scheme, issue 14) -------------
# cumulative since the run's start [J/m]: the walls' imposed motion's work on the
# grains, the external forces' work (the load on the top wall, gravity, the
# compression's speed cap), the energy the contacts dissipated (-sum r . u_mid)
FS_W_DRIVE = N_FS
FS_W_EXT = N_FS + 1
FS_DISS = N_FS + 2
N_FS = FS_DISS + 1
S_W_DRIVE = N_S       # FS_W_DRIVE at the row [J/m]
S_W_EXT = N_S + 1     # FS_W_EXT at the row [J/m]
S_DISS = N_S + 2      # FS_DISS at the row [J/m]
S_KE_TOT = N_S + 3    # grains' KE + the top wall's 1/2 M_w v_y^2 [J/m]
N_S = S_KE_TOT + 1

# ---- appended: position projection after the step (nscd.stabilisation, kernels/project.py) ----
IP_STABILISE = N_IP   # 0 none, 1 project x(t+dt), 2 project the next mid-step configuration
N_IP = IP_STABILISE + 1
FS_W_PROJ = N_FS      # the projection's work against the external forces, cumulative [J/m]
N_FS = FS_W_PROJ + 1
A_PROJ_SWEEPS = N_ACC  # projected Gauss-Seidel sweeps summed over steps
A_PROJ_MAX = N_ACC + 1  # largest displacement of one body by the projection [m]
N_ACC = A_PROJ_MAX + 1

# ---- appended: NLGS acceleration and contact order (issue 24 item 2; kernels/accel.py) ----
IP_ACCEL = N_IP       # 0 Aitken (IP_EXTRAP_EVERY) / none, 1 Anderson, 2 Nesterov momentum with restart
N_IP = IP_ACCEL + 1
IP_ACCEL_MEM = N_IP   # Anderson: the number of secant pairs kept (memory m >= 1)
N_IP = IP_ACCEL_MEM + 1
IP_CONTACT_ORDER = N_IP  # 0 list order, 1 by the warm-start impulse (largest first),
N_IP = IP_CONTACT_ORDER + 1  # 2 bottom-up (contact point y ascending), 3 top-down
ACCEL_NONE, ACCEL_ANDERSON, ACCEL_NESTEROV = 0, 1, 2
ORDER_LIST, ORDER_IMPULSE, ORDER_BOTTOM_UP, ORDER_TOP_DOWN = 0, 1, 2, 3
IP_ACCEL_EVERY = N_IP  # Anderson / Nesterov: move the impulses every k sweeps (k >= 1)
N_IP = IP_ACCEL_EVERY + 1
