"""Physical and model constants: the single source of truth.

All values are SI (m, kg, s, N, rad) unless the name says otherwise.
Sources: Nitschke et al. 2020 (Sci Rep 10:17655) supplement and the
BioMAC-Sim-Toolbox (Apache-2.0) gait3d_pelvis213 model, see ``NOTICE``.
"""

from __future__ import annotations

#: Standard gravity [m/s^2]; gravity vector in the world frame is (0, -G, 0) (y up).
GRAVITY = 9.80665

#: Gravity vector in the world frame [m/s^2] (x forward, y up, z right).
GRAVITY_VECTOR = (0.0, -GRAVITY, 0.0)

#: Model mass used for the body-weight unit [kg]: all segments without the two tali
#: (the toolbox and the paper treat the talus as massless).
BODY_MASS = 74.9646

#: Body weight [N] = BODY_MASS * GRAVITY. Contact/GRF quantities "in BW" divide by this.
BODY_WEIGHT = BODY_MASS * GRAVITY

# --- Contact model (paper S16-S19) -------------------------------------------------------
#: Vertical GRF of one foot above which the foot is in stance [BW] (the one stance
#: definition: ``analysis.gait.stance_phases``).
STANCE_THRESHOLD_BW = 0.05
#: Ground stiffness [BW/m].
CONTACT_STIFFNESS_BW_PER_M = 100.0
#: Ground damping [s/m].
CONTACT_DAMPING_S_PER_M = 0.75
#: Transition depth of the smooth penetration [m].
CONTACT_TRANSITION_DEPTH = 1e-3
#: Friction coefficient [-].
FRICTION_COEFFICIENT = 1.0
#: Friction transition velocity [m/s].
FRICTION_TRANSITION_VELOCITY = 1e-2

# --- Passive joint moments (paper S13-S14) -----------------------------------------------
#: Linear stiffness about the neutral angle [N m/rad].
PASSIVE_K1 = 1.0
#: Quadratic stiffness outside the passive range [N m/rad^2].
PASSIVE_K2 = 5000.0
#: Joint damping [N m s/rad].
PASSIVE_DAMPING = 1.0

# --- Arm torques (paper S15) -------------------------------------------------------------
#: Scale of the arm torque controls [N m per unit control]; controls are in [-5, 5].
ARM_TORQUE_SCALE = 10.0
#: Bound of the arm torque controls [-]: |m| <= 5, i.e. |torque| <= 50 N m.
ARM_CONTROL_LIMIT = 5.0
#: OpenSim name of the actuator of an arm torque (``controls.sto`` column, ``model.osim``).
ARM_ACTUATOR_NAME = "{dof}_torque"

# --- Muscle model (paper S2-S11, toolbox gait3d_pelvis213.c) -----------------------------
#: Activation time constant [s].
ACTIVATION_TIME = 0.01
#: Deactivation time constant [s].
DEACTIVATION_TIME = 0.04
#: Maximal shortening velocity [l_CE,opt/s].
MAX_CONTRACTION_VELOCITY = 10.0
#: Maximal eccentric force [F_ISO].
ECCENTRIC_FORCE_MAX = 1.8
#: Hill curvature constant A [-].
HILL_A = 0.25
#: Tendon strain at F_ISO (h in S10) [-].
TENDON_STRAIN_AT_FMAX = 0.04
#: Linear stiffness term k1 of PEE and SEE [N/m] (paper S9 "k1 = 1"; the toolbox's C code
#: uses 1 N/m in absolute units, which keeps a slack element nearly force-free. A k1 of
#: 1 F_ISO per normalised length would let a slack tendon push with tens of % of F_ISO.)
ELASTIC_LINEAR_STIFFNESS = 1.0
#: CE damping [F_ISO s / l_CE,opt] (toolbox extra, 0.001 * sdot).
CE_DAMPING = 0.001
#: Pennation angle below which a muscle is treated as unpennated [rad].
PENNATION_EPSILON = 0.01
#: Activation-dependence of the maximal velocity: lambda = c0 + c1 * a.
VMAX_ACTIVATION_C0 = 0.5025
VMAX_ACTIVATION_C1 = 0.5341

# --- Tracking --------------------------------------------------------------------------
#: Variance floors of the tracked data (the toolbox's TrackingData.correctVariance): angles
#: (2°)² [rad²], ground reaction forces [BW²]; the tracking costs and the acceptance use them.
MIN_ANGLE_VARIANCE = (2.0 * 3.141592653589793 / 180.0) ** 2
MIN_GRF_VARIANCE = 0.0004

# --- Problem layout ----------------------------------------------------------------------
N_DOF = 33
N_MUSCLES = 92
N_ARM_TORQUES = 10
N_CONTACT_POINTS = 16
N_STATES = 2 * N_DOF + 2 * N_MUSCLES  # 250
N_CONTROLS = N_MUSCLES + N_ARM_TORQUES  # 102

# --- Straight running's forms -----------------------------------------------------------
#: ``RunningSettings.symmetry``: the whole cycle (the paper's problem), or its first half
#: with the second the mirror image (``transcription.symmetry``).
SYMMETRIES = ("full", "half")

# --- Many solves -------------------------------------------------------------------------
#: Policies of parallel random starts (``study.starts``): keep the first accepted start and
#: stop the others, or wait for all and keep the accepted one with the lowest objective.
START_POLICIES = ("first", "best")
#: Batch systems ``dask-jobqueue`` starts a study's workers on (``runmad sweep --cluster``).
JOBQUEUE_KINDS = ("slurm", "pbs", "sge")
