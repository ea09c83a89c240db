"""A stock highway-env 1.12.1 reference: the merge scenario on highway-env's own code paths.

:mod:`repro.sim.highway` rewrites highway-env's hot geometry and physics on Python floats (bit-identical
to the fast backend, ~1,000+ policy steps/s).  This module is the other end of the scale: "highway-env as
shipped, configured to the authors' fork" -- the speed a user of highway-env would see.  It runs

- stock ``StraightLane`` / ``SineLane`` (numpy geometry; only ``speed_limit=None``, override 1 of
  spec/highway-env-1.12-vs-fork.md), stock ``RoadNetwork`` (``get_closest_lane_index``, ``next_lane``,
  ``side_lanes``) and stock ``Road.neighbour_vehicles`` (merge-v0 semantics);
- stock ``Vehicle.step``, ``ControlledVehicle`` / ``MDPVehicle`` / ``IDMVehicle`` code (numpy scalars),
  with only the fork's overrides written the way highway-env writes them: steering wheel angle = slip
  angle (2), the fork's ``clip_actions``, the fork's IDM ``act`` order (3), the MOBIL constants and no
  1 m/s guard (4);
- collisions by :func:`repro.sim.rules.resolve_collisions` (5; the project's one collision rule), the
  sub-step loop of :class:`~repro.sim.highway.HighwayMergeEnv` (6), the speed grid (7);
- the observation through highway-env's own ``KinematicObservation`` (pandas), configured as the fork.
  Its neighbour rule (``Road.close_objects_to``: Euclidean distance < perception distance, stable sort by
  |lane distance|, see-behind, vehicles only) already is the fork's; only the perception distance
  (1.12.1: 5 x 40 m, the fork: 6 x 30 m) is configured.

Rewards, masks and info come from the shared episode logic (:class:`repro.sim.env.MergeEnv`).  Results
agree with the other backends to numpy-vs-libm round-off (``tests/sim/test_highway_stock.py``), not bit
for bit: numpy's ``dot`` and ``linalg.norm`` may round differently from the scalar formulas.  Used by
``repro bench sim`` as the "stock highway-env" speed reference; not registered in ``make_env``.
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.envs.common.observation import KinematicObservation
from highway_env.road.lane import SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import MDPVehicle

from repro.sim import road as geo
from repro.sim import rules
from repro.sim.highway import _LINE_TYPES, ForkIDMDecisions, HighwayMergeEnv, MergeRoad
from repro.sim.scene import Scene

# The fork's Kinematics observation (spec/highway-env-1.12-vs-fork.md, "Configuration only").
OBSERVATION_CONFIG = {
    "features": ["presence", "x", "y", "vx", "vy"],
    "vehicles_count": rules.OBS_VEHICLES,
    "features_range": {
        "x": [-rules.OBS_X_RANGE, rules.OBS_X_RANGE],
        "y": [-rules.OBS_Y_RANGE, rules.OBS_Y_RANGE],
        "vx": [-rules.OBS_V_RANGE, rules.OBS_V_RANGE],
        "vy": [-rules.OBS_V_RANGE, rules.OBS_V_RANGE],
    },
    "absolute": False,
    "order": "sorted",
    "normalize": True,
    "clip": False,
    "see_behind": True,
    "observe_intentions": False,
    "include_obstacles": False,
}


def stock_network() -> RoadNetwork:
    """highway-env's ``RoadNetwork`` of stock lanes, inserted in ``road.LANES`` order (the tie order of
    ``get_closest_lane_index``)."""
    net = RoadNetwork()
    for spec in geo.LANES:
        line_types = [_LINE_TYPES[t] for t in spec.line_types]
        if spec.kind == geo.SINE:
            lane = SineLane(spec.start, spec.end, spec.amplitude, spec.pulsation, spec.phase,
                            width=geo.LANE_WIDTH, line_types=line_types, forbidden=spec.forbidden,
                            speed_limit=None)
        else:
            lane = StraightLane(spec.start, spec.end, width=geo.LANE_WIDTH, line_types=line_types,
                                forbidden=spec.forbidden, speed_limit=None)
        net.add_lane(spec.index[0], spec.index[1], lane)
    assert list(net.lanes_dict()) == [spec.index for spec in geo.LANES], "graph order differs from LANES"
    return net


class StockMergeRoad(MergeRoad):
    """highway-env's ``Road`` (stock ``neighbour_vehicles``, merge-v0); only ``step`` resolves collisions
    with the scenario's rule (inherited from :class:`~repro.sim.highway.MergeRoad`)."""

    neighbour_vehicles = Road.neighbour_vehicles


class StockForkControl:
    """The fork's two low-level differences, in highway-env's own (numpy) style."""

    def clip_actions(self) -> None:
        """1.12.1's ``Vehicle.clip_actions`` as in the fork: the low-speed branch clips with
        ``MAX_SPEED - speed`` (sic)."""
        if self.crashed:
            self.action["steering"] = 0
            self.action["acceleration"] = -1.0 * self.speed
        self.action["steering"] = float(self.action["steering"])
        self.action["acceleration"] = float(self.action["acceleration"])
        if self.speed > self.MAX_SPEED:
            self.action["acceleration"] = min(self.action["acceleration"], 1.0 * (self.MAX_SPEED - self.speed))
        elif self.speed < -self.MAX_SPEED:
            self.action["acceleration"] = max(self.action["acceleration"], 1.0 * (self.MAX_SPEED - self.speed))

    def steering_control(self, target_lane_index) -> float:
        """1.12.1's ``ControlledVehicle.steering_control`` without the final ``atan(2 tan beta)``: the
        slip angle is the wheel angle."""
        target_lane = self.road.network.get_lane(target_lane_index)
        lane_coords = target_lane.local_coordinates(self.position)
        lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
        lane_future_heading = target_lane.heading_at(lane_next_coords)
        lateral_speed_command = -self.KP_LATERAL * lane_coords[1]
        heading_command = np.arcsin(np.clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
        heading_ref = lane_future_heading + np.clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip_angle = np.arcsin(np.clip(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1))
        steering_angle = np.clip(slip_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        return float(steering_angle)


class StockCAV(StockForkControl, MDPVehicle):
    """A CAV: stock ``MDPVehicle`` over the 5 speed levels."""

    def __init__(self, road, position, heading: float, speed: float, target_speed: float | None = None):
        super().__init__(road, position, heading, speed, target_speed=target_speed,
                         target_speeds=rules.SPEED_LEVELS)


class StockHDV(StockForkControl, ForkIDMDecisions, IDMVehicle):
    """An HDV: stock ``IDMVehicle`` (IDM, MOBIL, ``desired_gap``, ``step``) with the fork's constants and
    decisions (:class:`~repro.sim.highway.ForkIDMDecisions`)."""


class _ObservationHost:
    """The attributes of an ``AbstractEnv`` that ``KinematicObservation`` reads; the perception
    distance is the fork's 6 x 30 m."""

    PERCEPTION_DISTANCE = rules.PERCEPTION_DISTANCE

    def __init__(self):
        self.road = None
        self.vehicle = None


class StockHighwayMergeEnv(HighwayMergeEnv):
    """The merge scenario on stock highway-env 1.12.1 code paths plus the fork's overrides; the
    observation from highway-env's ``KinematicObservation``."""

    backend = "highway-stock"
    road_class = StockMergeRoad
    cav_class = StockCAV
    hdv_class = StockHDV

    def __init__(self, mode: str = "easy", **config):
        super().__init__(mode, **config)
        self.network = stock_network()
        self._host = _ObservationHost()
        self.observation_type = KinematicObservation(self._host, **OBSERVATION_CONFIG)

    def _place(self, scene: Scene) -> None:
        super()._place(scene)
        self._host.road = self.road

    def observe_kinematics(self) -> np.ndarray:
        """(n_cav, 5, 5) float32: ``KinematicObservation.observe()`` with each CAV as the observer."""
        obs = np.zeros((len(self.cavs), rules.OBS_VEHICLES, rules.OBS_FEATURES), np.float32)
        for i, cav in enumerate(self.cavs):
            self.observation_type.observer_vehicle = cav
            obs[i] = self.observation_type.observe()
        return obs

    def _observe(self, changed=None):
        _, info = super()._observe(changed)  # rewards, masks, info: the shared rules
        return self.observe_kinematics(), info
