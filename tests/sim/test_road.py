"""repro.sim.road: the road's lane table as data (no numba, no torch); its geometry kernels in road_kernels."""

import subprocess
import sys

from repro.sim import road, road_kernels


def test_reading_the_geometry_loads_neither_numba_nor_torch():
    code = ("import sys, repro.sim.road, repro.sim.scene; "
            "print(sorted(m for m in ('numba', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_kernels_read_the_tables_geometry():
    """The data and the kernels describe one road: a lane's start point is at (0, 0) of its frame, its end at
    its length; the obstacle is the merge section's end."""
    for code in range(road.N_ALL_LANES):
        x, y = road_kernels.lane_position(code, 0.0, 0.0)
        s, r = road_kernels.local_coordinates(code, x, y)
        assert abs(s) < 1e-9 and abs(r) < 1e-9
        x, y = road_kernels.lane_position(code, road.LANE_LENGTH[code], 0.0)
        assert abs(road_kernels.longitudinal(code, x, y) - road.LANE_LENGTH[code]) < 1e-9
    for spec in road.ROADS.values():
        assert road_kernels.obstacle_of(spec.net) == spec.obstacle
        assert road_kernels.lane_position(spec.merge_lane, road.LANE_LENGTH[spec.merge_lane], 0.0) == \
            tuple(map(float, road.NET_OBSTACLE[spec.net]))
