"""repro.scenario: the scenario's constants as plain data, the one definition every layer reads."""

import subprocess
import sys

from repro import scenario


def test_imports_neither_numba_nor_torch_nor_numpy():
    code = "import sys, repro.scenario; print(sorted(m for m in ('numba', 'torch', 'numpy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_clock():
    assert scenario.SUBSTEPS == 3 and scenario.DT == 1.0 / 15
    assert scenario.POLICY_STEPS / scenario.POLICY_FREQUENCY == 20.0  # s, the episode's time limit


def test_densities_give_the_vehicle_counts():
    assert scenario.MAX_CAV_BY_LANES == {1: {"easy": 3, "medium": 4, "hard": 6}, 2: {"easy": 4, "medium": 6, "hard": 8}}
    assert scenario.MAX_VEHICLES_BY_LANES[1] == {"easy": 6, "medium": 8, "hard": 11}
    assert scenario.obs_shape(1) == (5, 5) and scenario.obs_shape(2) == (8, 5)


def test_every_layer_reads_the_same_objects():
    from repro import task
    from repro.algos import config, evaluate
    from repro.sim import dynamics, env, road, rules, scene

    assert task.MODES is scene.MODES is env.MODES is scenario.MODES
    assert config.MAX_CAV_BY_LANES is scene.MAX_CAV_BY_LANES is scenario.MAX_CAV_BY_LANES
    assert dynamics.DT is env.DT is scenario.DT
    assert evaluate.N_ACTIONS == rules.N_ACTIONS == scenario.N_ACTIONS
    assert road.ROAD_END is scenario.ROAD_END and road.THROUGH_LANES is scenario.LANE_COUNTS
