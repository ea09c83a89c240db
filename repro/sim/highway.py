"""The reference backend: highway-env 1.12.1 subclassed to the authors' late-2020 fork.

The classes below are highway-env's own (``RoadNetwork``, ``StraightLane``/``SineLane``, ``Road``,
``MDPVehicle``, ``IDMVehicle``, ``Obstacle``, the ``EnvViewer``), with the overrides that
spec/highway-env-1.12-vs-fork.md lists and reference-code.md §1-2 describes:

- lanes without speed limit (HDVs keep their initial speed as IDM target);
- steering wheel angle = slip angle (the fork skips 1.12's ``atan(2 tan beta)``);
- the fork's ``clip_actions`` (crashed: no steering, brake to a stop; the ``40 - v`` clip, sic);
- HDVs: MOBIL gain 0.1, imposed braking 9.0, no 1 m/s guard, the fork's ``act`` order with the
  acceleration from the current lane's leader only;
- collisions by :func:`repro.sim.rules.resolve_collisions`, nothing of 1.12's impact logic.

Hot geometry and physics are written as the same formulas on Python floats (``math``, i.e. the C
library, which is also what numba calls): it is several times faster than numpy scalars and gives the
fast backend bit-identical floats to compare against.  Everything runs on one ``Road`` per episode; no
global random state is touched (highway-env's ``next_lane`` takes but never uses ``np_random``).
"""

from __future__ import annotations

import math
import os

import numpy as np
from highway_env import utils
from highway_env.road.lane import LineType, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from repro.scenario import CAV_COLOR, DT, HDV_COLOR, SUBSTEPS, rgb255
from repro.sim import dynamics as dyn
from repro.sim import road as geo
from repro.sim import rules
from repro.sim.env import MergeEnv
from repro.sim.scene import Scene
from repro.sim.state import TrafficState

_LINE_TYPES = {"continuous": LineType.CONTINUOUS_LINE, "striped": LineType.STRIPED, "none": LineType.NONE}


# --- lanes ---------------------------------------------------------------------------------------------
class _FloatGeometry:
    """highway-env's lane formulas on Python floats (no numpy temporaries in the hot loops)."""

    def _cache(self) -> None:
        self._sx, self._sy = float(self.start[0]), float(self.start[1])
        self._ux, self._uy = float(self.direction[0]), float(self.direction[1])
        self._heading = float(self.heading)
        self._length = float(self.length)
        self._half_width = self.width / 2

    def _straight_xy(self, x: float, y: float) -> tuple[float, float]:
        dx, dy = x - self._sx, y - self._sy
        return dx * self._ux + dy * self._uy, dx * -self._uy + dy * self._ux

    def _straight_position(self, longitudinal: float, lateral: float) -> np.ndarray:
        return np.array([self._sx + longitudinal * self._ux + lateral * -self._uy,
                         self._sy + longitudinal * self._uy + lateral * self._ux])

    def local_coordinates(self, position) -> tuple[float, float]:
        return self.local_xy(float(position[0]), float(position[1]))

    def on_lane_sr(self, s: float, r: float, margin: float) -> bool:
        """``on_lane`` from known lane coordinates."""
        return abs(r) <= self._half_width + margin and \
            -self.VEHICLE_LENGTH <= s < self._length + self.VEHICLE_LENGTH

    def distance_xy(self, x: float, y: float, heading: float | None) -> float:
        """``distance_with_heading`` (heading weight 1) of a world point."""
        s, r = self.local_xy(x, y)
        d = abs(r) + max(s - self._length, 0.0) + max(0.0 - s, 0.0)
        if heading is not None:
            d += abs(utils.wrap_to_pi(heading - self.heading_at(s)))
        return d

    def distance_with_heading(self, position, heading, heading_weight: float = 1.0):
        if heading_weight != 1.0:
            return super().distance_with_heading(position, heading, heading_weight)
        return self.distance_xy(float(position[0]), float(position[1]), heading)


class MergeStraightLane(_FloatGeometry, StraightLane):
    """``StraightLane`` without speed limit (HDVs keep their own desired speed)."""

    def __init__(self, start, end, line_types, forbidden: bool):
        StraightLane.__init__(self, start, end, width=geo.LANE_WIDTH, line_types=line_types,
                              forbidden=forbidden, speed_limit=None)
        self._cache()

    def local_xy(self, x: float, y: float) -> tuple[float, float]:
        return self._straight_xy(x, y)

    def position(self, longitudinal: float, lateral: float) -> np.ndarray:
        return self._straight_position(longitudinal, lateral)

    def heading_at(self, longitudinal: float) -> float:
        return self._heading


class MergeSineLane(_FloatGeometry, SineLane):
    """``SineLane`` (the ramp's S-bend) without speed limit."""

    def __init__(self, start, end, amplitude, pulsation, phase, line_types, forbidden: bool):
        SineLane.__init__(self, start, end, float(amplitude), float(pulsation), float(phase),
                          width=geo.LANE_WIDTH, line_types=line_types, forbidden=forbidden, speed_limit=None)
        self._cache()

    def local_xy(self, x: float, y: float) -> tuple[float, float]:
        s, r = self._straight_xy(x, y)
        return s, r - self.amplitude * math.sin(self.pulsation * s + self.phase)

    def position(self, longitudinal: float, lateral: float) -> np.ndarray:
        return self._straight_position(
            longitudinal, lateral + self.amplitude * math.sin(self.pulsation * longitudinal + self.phase))

    def heading_at(self, longitudinal: float) -> float:
        return self._heading + math.atan(
            self.amplitude * self.pulsation * math.cos(self.pulsation * longitudinal + self.phase))


class MergeRoadNetwork(RoadNetwork):
    """The merge road ``repro.sim.road.ROADS[lanes]`` (default: the single through-lane road), lanes
    inserted in its order (it fixes the tie order of ``get_closest_lane_index``, mirrored by
    ``road.closest_lane``)."""

    def __init__(self, lanes: int = 1):
        super().__init__()
        self.spec = geo.road_spec(lanes)
        for spec in self.spec.lanes:
            line_types = [_LINE_TYPES[t] for t in spec.line_types]
            if spec.kind == geo.SINE:
                lane = MergeSineLane(spec.start, spec.end, spec.amplitude, spec.pulsation, spec.phase,
                                     line_types, spec.forbidden)
            else:
                lane = MergeStraightLane(spec.start, spec.end, line_types, spec.forbidden)
            self.add_lane(spec.index[0], spec.index[1], lane)
        self._indexed = [(spec.index, self.get_lane(spec.index)) for spec in self.spec.lanes]
        assert [i for i, _ in self._indexed] == list(self.lanes_dict()), "graph order differs from the road's"

    def get_closest_lane_index(self, position, heading: float | None = None):
        x, y = float(position[0]), float(position[1])
        best, best_d = None, math.inf
        for index, lane in self._indexed:
            d = lane.distance_xy(x, y, heading)
            if d < best_d:  # first minimum, as np.argmin
                best, best_d = index, d
        return best


# --- road: the fork's neighbour search and collision handling ------------------------------------------
class MergeRoad(Road):
    """One episode's road: vehicles (CAVs first, then HDVs) and the obstacle closing the merge lane."""

    def __init__(self, network: MergeRoadNetwork):
        # A private generator so that nothing can fall back to numpy's global one (nothing draws from it).
        super().__init__(network=network, vehicles=[], road_objects=[], np_random=np.random.default_rng(0),
                         record_history=False, neighbour_vehicles_connected_lanes=False)
        self.obstacle_hit = False
        self.net = getattr(network, "spec", geo.SINGLE).net  # a stock network: the single-lane road

    def neighbour_vehicles(self, vehicle, lane_index=None):
        """Leader and follower on one lane segment (merge-v0 semantics, no connected segments): the
        others, obstacle included, within 1 m of the lane's width and 5 m of its ends, projected on it."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        s_front = s_rear = None
        v_front = v_rear = None
        for v in self.vehicles + self.objects:
            if v is vehicle:
                continue
            s_v, lat_v = lane.local_coordinates(v.position)
            if not lane.on_lane_sr(s_v, lat_v, 1.0):
                continue
            if s <= s_v and (s_front is None or s_v <= s_front):
                s_front, v_front = s_v, v
            if s_v < s and (s_rear is None or s_v > s_rear):
                s_rear, v_rear = s_v, v
        return v_front, v_rear

    def step(self, dt: float) -> None:
        """Move every vehicle, then resolve collisions with the scenario's one rule."""
        vehicles = self.vehicles
        for v in vehicles:
            v.step(dt)
        n = len(vehicles)
        state = np.array([(v.position[0], v.position[1], v.heading, v.speed) for v in vehicles]).T.copy()
        crashed = np.array([v.crashed for v in vehicles], np.bool_)
        speed = state[3]
        if rules.resolve_collisions(state[0], state[1], state[2], speed, crashed, n, self.net):
            self.obstacle_hit = True
            for o in self.objects:
                o.hit = True
        for i, v in enumerate(vehicles):
            v.speed = float(speed[i])
            v.crashed = bool(crashed[i])


# --- vehicles ------------------------------------------------------------------------------------------
class ForkKinematics:
    """The fork's bicycle step, action clipping and steering conversion, for CAVs and HDVs alike.

    The controller gains are highway-env 1.12.1's (the fork wrote KP_LATERAL as KP_HEADING / 3, one ulp
    below 1.12's 1 / 0.6; docs/deviations.md)."""

    def clip_actions(self) -> None:
        if self.crashed:
            self.action["steering"] = 0
            self.action["acceleration"] = -1.0 * self.speed
        self.action["steering"] = float(self.action["steering"])
        acc = self.action["acceleration"] = float(self.action["acceleration"])
        if self.speed > self.MAX_SPEED:
            self.action["acceleration"] = min(acc, 1.0 * (self.MAX_SPEED - self.speed))
        elif self.speed < -self.MAX_SPEED:  # (sic) the fork clips towards +40 here, not -40
            self.action["acceleration"] = max(acc, 1.0 * (self.MAX_SPEED - self.speed))

    def step(self, dt: float) -> None:
        """Kinematic bicycle, explicit Euler with the old heading and speed; then the lane update."""
        self.clip_actions()
        beta = math.atan(1 / 2 * math.tan(self.action["steering"]))
        v, h = self.speed, self.heading
        p = self.position
        p[0] = float(p[0]) + v * math.cos(h + beta) * dt
        p[1] = float(p[1]) + v * math.sin(h + beta) * dt
        self.heading = h + v * math.sin(beta) / (self.LENGTH / 2) * dt
        self.speed = v + self.action["acceleration"] * dt
        self.on_state_update()

    def steering_control(self, target_lane_index) -> float:
        """Lateral P-control cascade; the heading-rate command becomes a slip angle that the fork uses
        directly as the wheel angle."""
        lane = self.road.network.get_lane(target_lane_index)
        s, r = lane.local_coordinates(self.position)
        future_heading = lane.heading_at(s + self.speed * self.TAU_PURSUIT)
        lateral_speed_command = -self.KP_LATERAL * r
        v = utils.not_zero(self.speed)
        heading_command = math.asin(min(max(lateral_speed_command / v, -1.0), 1.0))
        heading_ref = future_heading + min(max(heading_command, -math.pi / 4), math.pi / 4)
        heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        steering = math.asin(min(max(self.LENGTH / 2 / v * heading_rate_command, -1.0), 1.0))
        return float(min(max(steering, -self.MAX_STEERING_ANGLE), self.MAX_STEERING_ANGLE))


class MergeCAV(ForkKinematics, MDPVehicle):
    """A CAV: MDPVehicle over the 5 speed levels; meta-actions through ``MDPVehicle.act``."""

    def __init__(self, road, position, heading: float, speed: float, target_speed: float | None = None):
        # MDPVehicle snaps the target (default: the initial speed) to the nearest level.
        super().__init__(road, position, heading, float(speed), target_speed=target_speed,
                         target_speeds=rules.SPEED_LEVELS)


class ForkIDMDecisions:
    """The fork's HDV decisions, shared by this backend and the stock-highway-env reference: ``act`` in the
    old order (leader on the current lane first, then follow_road and MOBIL, then the controls; the
    acceleration from the current lane's leader only) and MOBIL's ``change_lane_policy`` without 1.12.1's
    "only when moving" guard, with the fork's MOBIL constants.  They call the vehicle's own geometry and IDM
    methods, so each backend keeps its arithmetic."""

    POLITENESS = 0.0
    LANE_CHANGE_MIN_ACC_GAIN = 0.1
    LANE_CHANGE_MAX_BRAKING_IMPOSED = 9.0
    LANE_CHANGE_DELAY = 1.0

    def act(self, action=None) -> None:
        if self.crashed:
            return
        # The fork's order: leader on the current lane first, then lane decision, then controls.
        front, rear = self.road.neighbour_vehicles(self)
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        steering = self.steering_control(self.target_lane_index)
        acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front, rear_vehicle=rear)
        acceleration = min(max(acceleration, -self.ACC_MAX), self.ACC_MAX)
        Vehicle.act(self, {"steering": steering, "acceleration": acceleration})

    def change_lane_policy(self) -> None:
        """MOBIL every LANE_CHANGE_DELAY; abort a change when another vehicle cuts into the same lane."""
        if self.lane_index != self.target_lane_index:
            if self.lane_index[:2] == self.target_lane_index[:2]:
                for v in self.road.vehicles:
                    if (v is not self and v.lane_index != self.target_lane_index
                            and isinstance(v, ControlledVehicle)
                            and v.target_lane_index == self.target_lane_index):
                        d = self.lane_distance_to(v)
                        if 0 < d < self.desired_gap(self, v):
                            self.target_lane_index = self.lane_index
                            break
            return
        if not utils.do_every(self.LANE_CHANGE_DELAY, self.timer):
            return
        self.timer = 0
        for lane_index in self.road.network.side_lanes(self.lane_index):
            if not self.road.network.get_lane(lane_index).is_reachable_from(self.position):
                continue
            # (no "only when moving" guard in the fork)
            if self.mobil(lane_index):
                self.target_lane_index = lane_index


class MergeHDV(ForkKinematics, ForkIDMDecisions, IDMVehicle):
    """An HDV: IDM + MOBIL with the fork's constants and ``act`` order; deterministic."""

    def __init__(self, road, position, heading: float, speed: float, target_speed: float | None = None):
        # Timer starts at (x + y) * pi mod 1 s (highway-env), so HDVs do not all decide in the same sub-step.
        super().__init__(road, position, heading, float(speed), target_speed=target_speed)
        self.timer = float(self.timer)
        self.target_speed = float(self.target_speed)

    def step(self, dt: float) -> None:
        self.timer += dt
        ForkKinematics.step(self, dt)

    def acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None) -> float:
        """IDM; desired speed = the vehicle's target speed, no lane speed limit."""
        if not ego_vehicle:
            return 0
        target = utils.not_zero(getattr(ego_vehicle, "target_speed", 0))
        acc = self.COMFORT_ACC_MAX * (1 - (max(ego_vehicle.speed, 0) / target) ** self.DELTA)
        if front_vehicle:
            d = ego_vehicle.lane_distance_to(front_vehicle)
            q = self.desired_gap(ego_vehicle, front_vehicle) / utils.not_zero(d)
            acc -= self.COMFORT_ACC_MAX * (q * q)
        return acc

    def desired_gap(self, ego_vehicle, front_vehicle=None, projected: bool = True) -> float:
        """s* = s0 + v T + v dv / (2 sqrt(a b)), dv = velocity difference along the ego's heading; no
        max(0, .)."""
        ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
        v = ego_vehicle.speed
        ch, sh = math.cos(ego_vehicle.heading), math.sin(ego_vehicle.heading)
        if projected:
            vf, hf = front_vehicle.speed, front_vehicle.heading
            dv = (v * ch - vf * math.cos(hf)) * ch + (v * sh - vf * math.sin(hf)) * sh
        else:
            dv = v - front_vehicle.speed
        return self.DISTANCE_WANTED + v * self.TIME_WANTED + v * dv / (2 * math.sqrt(ab))

# --- rendering ---------------------------------------------------------------------------------------
class _ViewerHost:
    """The few attributes of an ``AbstractEnv`` that highway-env's ``EnvViewer`` reads."""

    def __init__(self, config: dict):
        self.config = config
        self.road = None
        self.vehicle = None
        self.observation_type = None
        self.action_type = None


class _FixedCamera:
    """A fixed camera target (``EnvViewer`` centres on ``observer_vehicle.position``)."""

    def __init__(self, position):
        self.position = np.asarray(position, dtype=float)


class MergeViewer:
    """highway-env's ``EnvViewer``, offscreen, on a fixed view of the merge area: 600 x 120 px at 3 px/m
    like the authors' videos, centred on the merge section.  Needs no display: SDL's video driver is
    ``dummy`` unless one is set (the viewer draws on offscreen surfaces only; without a driver set, SDL
    probes for a display and complains on stderr), and the viewer is kept enabled under it (1.12.1's
    disables itself there, although offscreen drawing works)."""

    CONFIG = {
        "offscreen_rendering": True,
        "screen_width": 600,
        "screen_height": 120,
        "scaling": 3,
        "centering_position": [0.5, 0.5],
        "render_agent": False,
        "simulation_frequency": 15,
        "real_time_rendering": False,
    }
    CENTRE = ((geo.MERGE_START + geo.MERGE_END) / 2, 5.0)

    def __init__(self):
        from highway_env.envs.common.graphics import EnvViewer

        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # read by pygame.display.init()
        self._host = _ViewerHost(dict(self.CONFIG))
        self._viewer = EnvViewer(self._host, self._host.config)
        self._viewer.enabled = True  # offscreen surfaces need no video driver
        self._viewer.observer_vehicle = _FixedCamera(self.CENTRE)

    def frame(self, road: Road) -> np.ndarray:
        """RGB image (H x W x 3, uint8) of ``road``: CAVs and HDVs in the pictures' colours
        (``repro.scenario.CAV_COLOR``, ``HDV_COLOR``; the viewer's own are the other way round), crashed vehicles
        red; a vehicle's own ``color`` over either.  The vehicles are left as they were."""
        own = [(v, getattr(v, "color", None)) for v in road.vehicles]
        for v, color in own:
            if color is None and not v.crashed:  # HDVs are IDM vehicles (the viewer's test too)
                v.color = rgb255(HDV_COLOR if isinstance(v, IDMVehicle) else CAV_COLOR)
        self._host.road = road
        self._host.vehicle = road.vehicles[0] if road.vehicles else None
        try:
            self._viewer.display()
        finally:
            for v, color in own:
                v.color = color
        return self._viewer.get_image()

    def close(self) -> None:
        self._viewer.close()


_RENDER_NETWORK: dict[int, MergeRoadNetwork] = {}


def render_state(viewer: MergeViewer | None, states: list[dict], lanes: int = 1) -> tuple[MergeViewer, np.ndarray]:
    """Draw vehicle states (``MergeEnv.vehicle_states()`` dicts, any backend) on the road with ``lanes``
    through lanes with highway-env's viewer (:meth:`MergeViewer.frame`); returns the viewer to reuse and the
    frame.  A state's optional ``"color"`` (RGB tuple) overrides the viewer's colour for that vehicle."""
    if viewer is None:
        viewer = MergeViewer()
    if lanes not in _RENDER_NETWORK:
        _RENDER_NETWORK[lanes] = MergeRoadNetwork(lanes)
    road = MergeRoad(_RENDER_NETWORK[lanes])
    road.objects.append(Obstacle(road, list(geo.road_spec(lanes).obstacle)))
    for st in states:
        cls = MergeCAV if st["kind"] == "cav" else MergeHDV
        v = cls(road, [st["x"], st["y"]], st["heading"], st["speed"])
        v.crashed = bool(st["crashed"])
        if st.get("color"):
            v.color = tuple(st["color"])
        road.vehicles.append(v)
    return viewer, viewer.frame(road)


# --- the environment -----------------------------------------------------------------------------------
class HighwayMergeEnv(MergeEnv):
    """The merge scenario on highway-env 1.12.1 vehicles (reference dynamics of the project)."""

    backend = "highway"
    # what a scene is built from (the stock-highway-env reference swaps these)
    road_class = MergeRoad
    cav_class = MergeCAV
    hdv_class = MergeHDV

    def __init__(self, mode: str = "easy", **config):
        super().__init__(mode, **config)
        self.network = MergeRoadNetwork(self.lanes)
        self._code = self.road_spec.code
        self.road: MergeRoad | None = None
        self.cavs: list[MergeCAV] = []
        self.hdvs: list[MergeHDV] = []
        self.obstacle: Obstacle | None = None
        self._is_cav = np.zeros(0, np.bool_)
        self._viewer: MergeViewer | None = None

    # --- backend interface ---------------------------------------------------------------------------
    def _place(self, scene: Scene) -> None:
        road = self.road_class(self.network)
        self.obstacle = Obstacle(road, list(self.road_spec.obstacle))
        road.objects.append(self.obstacle)
        cavs, hdvs = [], []
        for spec in scene.vehicles:
            lane = self.network.get_lane(spec.lane)
            position, heading = lane.position(spec.s, 0.0), lane.heading_at(spec.s)
            if spec.kind == "cav":
                cavs.append(self.cav_class(road, position, heading, spec.speed, spec.target_speed))
            else:
                hdvs.append(self.hdv_class(road, position, heading, spec.speed, spec.target_speed))
        road.vehicles = cavs + hdvs
        self.road, self.cavs, self.hdvs = road, cavs, hdvs
        self._is_cav = np.array([True] * len(cavs) + [False] * len(hdvs), np.bool_)

    def _simulate(self, actions: np.ndarray, stop_on_time: bool) -> None:
        for k in range(SUBSTEPS):
            if k == 0:  # the meta-action is applied once per policy step
                for cav, a in zip(self.cavs, actions, strict=True):
                    cav.act(rules.ACTION_NAMES[int(a)])
            self.road.act()
            self.road.step(DT)
            if stop_on_time or any(c.crashed for c in self.cavs):
                break

    def arrays(self) -> tuple:
        vehicles = self.road.vehicles
        state = np.array([(v.position[0], v.position[1], v.heading, v.speed) for v in vehicles],
                         np.float64).reshape(-1, 4).T.copy()
        lane = np.array([self._code[v.lane_index] for v in vehicles], np.int64)
        crashed = np.array([v.crashed for v in vehicles], np.bool_)
        speed_index = np.array([int(v.speed_index) for v in self.cavs] + [-1] * len(self.hdvs), np.int64)
        return state[0], state[1], state[2], state[3], lane, crashed, self._is_cav.copy(), speed_index

    def traffic_state(self):
        """A snapshot of the vehicles in the fast backend's array layout (what the safety supervisor
        predicts from; the dynamics of both backends are the same, so are its predictions)."""
        vehicles = self.road.vehicles
        state = TrafficState.empty(max(self.max_vehicles + 1, len(vehicles)))
        state.n, state.n_cav = len(vehicles), len(self.cavs)
        f, k = state.f, state.k
        for i, v in enumerate(vehicles):
            cav = i < state.n_cav
            f[dyn.X, i], f[dyn.Y, i] = v.position
            f[dyn.H, i], f[dyn.V, i] = v.heading, v.speed
            f[dyn.TSPEED, i] = v.target_speed
            f[dyn.TIMER, i] = 0.0 if cav else v.timer
            f[dyn.STEER, i], f[dyn.ACC, i] = v.action["steering"], v.action["acceleration"]
            k[dyn.LANE, i] = self._code[v.lane_index]
            k[dyn.TLANE, i] = self._code[v.target_lane_index]
            k[dyn.SIDX, i] = int(v.speed_index) if cav else -1
            k[dyn.CAV, i] = cav
            k[dyn.CRASHED, i] = v.crashed
        return state

    # --- inspection -------------------------------------------------------------------------------------
    @property
    def vehicles(self) -> list:
        """The highway-env vehicles, CAVs first (for debugging)."""
        return list(self.road.vehicles) if self.road is not None else []

    def render(self):
        """An RGB frame (H x W x 3, uint8) of the merge area, drawn by highway-env's ``EnvViewer``."""
        if self.render_mode is None:
            return None
        if self.render_mode != "rgb_array":
            raise ValueError(f"render_mode {self.render_mode!r} is not supported; use 'rgb_array'")
        if self.road is None:
            raise RuntimeError("call reset() before render()")
        if self._viewer is None:
            self._viewer = MergeViewer()
        return self._viewer.frame(self.road)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
        self._viewer = None
