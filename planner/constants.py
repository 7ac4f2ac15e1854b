"""Every geometric and algorithmic constant of the project, in one place.

Sources: paper appendix §7.1-7.4 (skills, dmax, planner weights) and the
geometry of the original implementation (box, drawer, rods). Distances in
metres, angles in radians.
"""

from __future__ import annotations

import math

# --- package / file schema -------------------------------------------------
SCHEMA_VERSION = 1

# --- names used everywhere (CLI, files, JSON keys) ---------------------------
TASKS = ("rod-in-box", "rod-in-drawer")
SKILLS = ("pick", "lift-and-drop", "open-drawer")
MODELS = ("simulator", "analytical-pick-place", "analytical-drawer")
METHODS = ("ours", "one-queue", "simulator-only", "analytical-only", "random-model")

# --- rods ----------------------------------------------------------------------
ROD_WIDTH = 0.023  # w: extent along the rod's local x (the axis the gripper closes on)
ROD_LENGTH = 0.185  # l: extent along the rod's local y
ROD_HEIGHT = 0.023  # h
ROD_HALF_EXTENTS = (ROD_WIDTH / 2, ROD_LENGTH / 2, ROD_HEIGHT / 2)
ROD_NOMINAL_MASS = 0.050  # kg
# Grasp candidates (the original's): the centre and 1 cm from each end, i.e. 0 and +-8.25 cm.
GRASP_END_MARGIN = 0.01
GRASP_OFFSETS = (0.0, ROD_LENGTH / 2 - GRASP_END_MARGIN, -(ROD_LENGTH / 2 - GRASP_END_MARGIN))
# Pick needs the rod nearest the grasp to lie on a surface (the original's z check).
PICK_MAX_ROD_Z = 0.03

# --- skill hyperparameters (appendix §7.1) ----------------------------------------
EPS_GRIPPER = 0.005  # commanded closing width is w - EPS_GRIPPER
GRIPPER_CLOSED_TOL = 0.005  # Pick terminates once width <= w + this (closed on the rod)
EPS_P = 0.01  # position tolerance of the termination conditions
EPS_PSI = math.radians(5.0)  # yaw tolerance of the termination conditions
W_OPEN = 0.030  # gripper counts as open above this width (wider than w)
GRIPPER_MAX_WIDTH = 0.08  # Panda fingers: 2 x 0.04
GRIPPER_OPEN_WIDTH = 0.07  # width commanded when opening
IN_HAND_Z_TOL = 0.02  # a rod is "in hand" if its centre is within l/2 in xy and this in z

# Workspace of the precondition: a 0.5 m x 0.6 m rectangle in x and y.
WORKSPACE_X = (0.20, 0.70)
WORKSPACE_Y = (-0.35, 0.25)
WORKSPACE_Z = (0.0, 0.35)

Z_FREE = 0.18  # obstacle-free travel height for Pick and LiftAndDrop
Z_FREE_DRAWER = 0.22  # travel height of OpenDrawer (clears the chest top)
DROP_HEIGHT = 0.18  # LiftAndDrop releases at this height
# LiftAndDrop's generator (appendix 7.1.2, the original's): the *hand* is sampled around the goal
# point, uniform in radius up to 10 % of the box's smaller inner side (1.72 cm), with no knowledge
# of where the held rod sits in the hand or where it will land.
DROP_RADIUS = 0.1 * 0.172
# The drop's hand yaw: the goal's long side (world x) plus a uniform spread. The original's range
# is 0.2 rad wide (+-0.1); a recipe may widen it for a harder regime.
DROP_YAW_CENTRE = 0.0
DROP_YAW_SPREAD = 0.1
# Hand yaws a drop may command: beyond this the wrist nears its joint limits.
HAND_YAW_LIMIT = 2.0

# OpenDrawer parameter generator (appendix §7.1.3)
DRAWER_GRASP_BEHIND_FRONT = 0.02  # 2 cm behind the front, in +y
DRAWER_GRASP_X_OFFSET = 0.01  # 1 cm off centre in x
DRAWER_GRASP_ABOVE_BOTTOM = 0.04  # 4 cm above the drawer bottom
Y_OPEN_RANGE = (0.14, 0.17)

# --- box (RodInBox), its true orientation: long side along x --------------------------
BOX_CENTER = (0.43, -0.127)
BOX_INNER = (0.21, 0.172)  # inner size in x and y
BOX_DEPTH = 0.116
BOX_WALL = 0.014
BOX_FLOOR_THICK = 0.006  # the box bottom; its upper face is the box floor
BOX_HEURISTIC_Z = 0.008
BOX_TABLE_FRICTION = 0.5
# "Lying flat": a rod's centre at most this far above where it would lie flat on its support.
FLAT_Z_TOL = 0.02
# Judge of success on the world's true poses: the rod's top corners at most this far above the
# height of a rod lying flat, and its footprint this far inside the walls (none: the walls are hard).
FLAT_CORNER_TOL = 0.02

# --- chest and drawer (RodInDrawer); the drawer opens along -y ---------------------------
CHEST_CENTER_X = 0.40
CHEST_FRONT_Y = 0.17  # y of the chest opening; the closed drawer's front sticks out 6 cm in front of it
CHEST_DEPTH = 0.42  # along +y from the opening
CHEST_HEIGHT = 0.14  # top panel's upper face
CHEST_WALL = 0.01
DRAWER_INNER_X = 0.23
DRAWER_LENGTH = 0.38  # along y
DRAWER_BOTTOM_Z = 0.005  # lower face of the drawer bottom
DRAWER_BOTTOM_THICK = 0.01
DRAWER_FRONT_HEIGHT = 0.08
DRAWER_SIDE_HEIGHT = 0.07
DRAWER_WALL = 0.01
DRAWER_FRONT_Y_CLOSED = 0.11  # the state's drawer position is the front panel's centre
DRAWER_TRAVEL = 0.21  # prismatic joint range [0, travel]
DRAWER_OPEN_Y = 0.08  # the drawer is "open" when its front y <= this
DRAWER_FLOOR_Z = DRAWER_BOTTOM_Z + DRAWER_BOTTOM_THICK  # upper face of the drawer bottom
CHEST_CLEARANCE = 0.005  # between each side of the drawer and the chest's
CHEST_INNER_HALF_X = DRAWER_INNER_X / 2 + DRAWER_WALL + CHEST_CLEARANCE  # to a chest side's inner face

# --- start-state distributions ----------------------------------------------------------------
BOX_ROD_X = (0.40, 0.58)
BOX_ROD_Y = (0.10, 0.18)
DRAWER_ROD_X = (0.28, 0.56)
DRAWER_ROD_Y = (-0.30, -0.20)
ROD_YAW = (0.0, math.radians(270.0))
EE_START = (0.40, 0.0, 0.25)  # start pose of the end effector, yaw 0
ROD_CLEARANCE = 0.05  # rods start at least this far apart (room for the open fingers)
FIXTURE_CLEARANCE = 0.02  # and at least this far from the box or the drawer's sweep

# --- planner (appendix §7.4) ------------------------------------------------------------------
# Models ordered slowest to fastest per task; weights w_i per queue; epsilon of WA*.
TASK_MODELS = {
    "rod-in-box": ("simulator", "analytical-pick-place"),
    "rod-in-drawer": ("simulator", "analytical-drawer", "analytical-pick-place"),
}
QUEUE_WEIGHTS = {"rod-in-box": (10.0, 1.0), "rod-in-drawer": (10.0, 1.1, 1.0)}
EPSILON = {"rod-in-box": 5.0, "rod-in-drawer": 10.0}
PARAMS_PER_SKILL = 5
MAX_PARAMS_PER_SKILL = 1000  # one expansion generates them all before the timeout is looked at
PLANNER_TIMEOUT_S = 300.0
PLANNER_MAX_EXPANSIONS = 10_000

# dmax per task and skill (appendix Table 5), metres. They are also the task's tolerance: a model
# whose deviation reaches it was wrong (the judge of trusted-and-wrong and of data-chosen dmax).
DMAX = {
    "rod-in-box": {"pick": 0.03, "lift-and-drop": 0.08},
    "rod-in-drawer": {"open-drawer": 0.06, "pick": 0.03, "lift-and-drop": 0.05},
}

# Contact-aware deviation: a rod predicted on the wrong support (box floor, rim, drawer, chest top,
# floor, in hand) adds this many metres; more than any task's tolerance, so a wrong contact mode is
# always "wrong".
CONTACT_PENALTY = 0.10
DEVIATIONS = ("paper", "contact")
# How collection's exploring episodes use the MDEs (planner.mde.MDESet.exploring): "widen" trusts a
# model up to (1 + band) x dmax, "boundary" only within [(1 - band), (1 + band)) x dmax,
# "disagreement" only where a committee of MDE sets trained with different seeds disagrees on the
# precondition (planner.mde.Committee; no band).
EXPLORE_RULES = ("widen", "boundary", "disagreement")
DISAGREEMENT = "disagreement"
# Precision target of data-chosen dmax: MDE < dmax must mean deviation < tolerance this often on
# the validation split.
DMAX_PRECISION = 0.95

TASK_SKILLS = {
    "rod-in-box": ("pick", "lift-and-drop"),
    "rod-in-drawer": ("open-drawer", "pick", "lift-and-drop"),
}

# --- MDE training (appendix §7.3, Table 4) ----------------------------------------------------
MDE_HIDDEN = 64
MDE_LAYERS = 2
MDE_LR = 5e-3
MDE_WEIGHT_DECAY = 5e-3
LOSS_C1_UNDER = 3.0
LOSS_C2_OVER = 1.0
TEST_FRACTION = 0.15
# Validation: early stopping and the choice of dmax. 15 %, not the original's 5 %: at the paper's
# size 5 % is 1-2 episodes, too few to choose a threshold on.
VAL_FRACTION = 0.15
# Early stopping (appendix §7.3): "of the augmented dataset, 5 % were removed from the training set
# to use for validation which informed early stopping". The held-out validation episodes (a few raw
# transitions at the paper's size) still choose dmax; stopping on them picked epoch 1 for most pairs.
EARLY_STOP_FRACTION = 0.05
EARLY_STOPPING = ("augmented", "episodes")
NOISE_STATE_SIGMA = 0.01
NOISE_PARAM_SIGMA = 0.03

# Skill parameters, in order. OpenDrawer: start pose then the final y of the pull.
SKILL_PARAMS = {
    "pick": ("x", "y", "z", "yaw"),
    "lift-and-drop": ("x", "y", "z", "yaw"),
    "open-drawer": ("x", "y", "z", "yaw", "y_final"),
}
