"""The scenario's constants, as plain data (no numba, no torch): the one definition every layer imports.

Traffic modes and densities (reference-code.md §1.2; DECISIONS.md §6 for two through lanes), the CAVs'
meta-actions (§5.1), the clock (§1.4: 15 Hz simulation, 5 Hz policy, 100 policy steps), the observation
(§3: ego + 4 neighbours x 5 features; N = 8 with two through lanes, paper §V-G), the supervisor's modes and
the road's geometry (§1.1).  ``repro.sim`` builds the road, the rules and the dynamics on these; the light
layers (configs, evaluation buffers, experiment declarations, the CLI, the figures) read them here without
importing the simulator.
"""

from __future__ import annotations

# the scenario's name for other tools: BenchMARL's environment (repro.interop), marl-eval's (repro export)
NAME = "repro_merge"

# --- traffic --------------------------------------------------------------------------------------------
MODES = ("easy", "medium", "hard")
LANE_COUNTS = (1, 2)  # through lanes: 1 (the paper's main scenario) or 2 (§V-G)
# Inclusive ranges of (CAV, HDV) counts per mode.
DENSITY = {
    "easy": ((1, 3), (1, 3)),
    "medium": ((2, 4), (2, 4)),
    "hard": ((4, 6), (3, 5)),
}
# Two through lanes: CAVs and as many HDVs.
DENSITY_MULTI = {
    "easy": ((2, 4), (2, 4)),
    "medium": ((4, 6), (4, 6)),
    "hard": ((6, 8), (6, 8)),
}
DENSITY_BY_LANES = {1: DENSITY, 2: DENSITY_MULTI}
MAX_CAV_BY_LANES = {lanes: {m: d[m][0][1] for m in MODES} for lanes, d in DENSITY_BY_LANES.items()}
MAX_CAV_ALL = max(c for by_mode in MAX_CAV_BY_LANES.values() for c in by_mode.values())  # any scenario
MAX_VEHICLES_BY_LANES = {lanes: {m: d[m][0][1] + d[m][1][1] for m in MODES} for lanes, d in DENSITY_BY_LANES.items()}

# --- the CAVs' meta-actions -------------------------------------------------------------------------------
N_ACTIONS = 5
LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER = 0, 1, 2, 3, 4
ACTION_NAMES = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")

# --- the clock --------------------------------------------------------------------------------------------
SIM_FREQUENCY = 15  # Hz
POLICY_FREQUENCY = 5  # Hz
SUBSTEPS = SIM_FREQUENCY // POLICY_FREQUENCY  # simulation sub-steps per policy step
DT = 1.0 / SIM_FREQUENCY  # s, one sub-step
POLICY_STEPS = 100  # 20 s at 5 Hz; the time limit is terminal

# --- observations -----------------------------------------------------------------------------------------
OBS_VEHICLES = 5  # rows of an observation (ego + 4 neighbours), single through lane
OBS_VEHICLES_BY_LANES = {1: OBS_VEHICLES, 2: 8}
OBS_FEATURE_NAMES = ("presence", "x", "y", "vx", "vy")  # the columns of an observation row
OBS_FEATURES = len(OBS_FEATURE_NAMES)
SCENE_FEATURES = 6  # rows of MergeEnv.scene_state: presence, is_cav, x, y, vx, vy

# --- the safety supervisor --------------------------------------------------------------------------------
# Its variants (repro.safety): the paper's Algorithm 1 predicted with the simulator (DECISIONS.md §4) and the
# authors' code with its quirks (reference-code.md §6; docs/supervisor.md, "Legacy mode").
SUPERVISOR_MODES = ("paper", "legacy")
# The longest safety-supervisor horizon T_n in policy steps: Table II's longest, what both supervisors'
# workspaces are sized for; every --tn is bounded by it (a longer one costs minutes per episode).
TN_MAX = 14


def obs_shape(lanes: int = 1) -> tuple[int, int]:
    """(vehicles, features) of one CAV's observation on the road with ``lanes`` through lanes."""
    return OBS_VEHICLES_BY_LANES[lanes], OBS_FEATURES


# --- pictures ---------------------------------------------------------------------------------------------
# The vehicles' colours in every picture (the figures, the episode videos, the notebooks), as the paper's Fig. 1
# has them: CAVs blue, HDVs green (seaborn's "deep" blue and green, repro.figures.style.DEEP[0] and [2]).
CAV_COLOR = "#4c72b0"
HDV_COLOR = "#55a868"


def rgb255(color: str) -> tuple[int, int, int]:
    """A ``#rrggbb`` colour as 0-255 integers (what highway-env's viewer draws with)."""
    return tuple(int(color[i:i + 2], 16) for i in (1, 3, 5))


# --- the road (m) -----------------------------------------------------------------------------------------
LANE_WIDTH = 4.0
ENDS = (220.0, 100.0, 100.0, 100.0)  # before, converging, merge, after
MERGE_START = ENDS[0] + ENDS[1]  # 320: entrance of the merge section
MERGE_END = MERGE_START + ENDS[2]  # 420: end of the merge section, where the obstacle stands
ROAD_END = MERGE_END + ENDS[3]  # 520
RAMP_Y = 6.5 + 4.0  # 10.5 (single through lane; the ramp moves down one lane width per extra lane)
