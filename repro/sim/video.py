"""Episode videos: every 1/15 s sub-step of an episode drawn with highway-env's viewer.

An environment advances one policy step (3 sub-steps) per call.  To see the sub-steps, the state before
each step is copied (``env.traffic_state()``, both backends) and the step's executed meta-actions are
replayed on the copy sub-step by sub-step with the simulator's own dynamics
(:func:`repro.sim.dynamics.substep`, the supervisor's prediction code path without noise); the last
replayed sub-step must equal the environment's state after the step bit for bit, or the recording stops
with an error.  The frames are then drawn by highway-env's ``EnvViewer`` (offscreen, no display needed)
on a view of the whole road, 3 px/m like the authors' videos, with a caption per frame.  CAVs are blue,
HDVs green (the pictures' colours, ``repro.scenario.CAV_COLOR`` / ``HDV_COLOR``), crashed vehicles red; a CAV
whose proposed action the safety supervisor replaced is orange for the 3 sub-steps of that policy step and
named in the caption.

``record_episode(env, act, seed)`` -> sub-steps; ``render_frames(substeps, lanes)`` -> RGB arrays;
``write_video(frames, path)`` -> a GIF (imageio + Pillow) or an MP4 (needs imageio-ffmpeg).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from repro import runs
from repro.scenario import DT, POLICY_STEPS, SIM_FREQUENCY, SUBSTEPS
from repro.sim import dynamics as dyn
from repro.sim import road, rules

REPLACED_COLOR = (255, 140, 0)  # orange: not one of the viewer's own colours
CAPTION_PX = 32
VIDEO_FORMATS = (".gif", ".mp4")


@dataclass(frozen=True)
class SubStep:
    """The scene after sub-step ``substep`` (1..3) of policy step ``step`` (1..100); ``index`` counts
    sub-steps from the episode start (time = index / 15 s)."""

    index: int
    step: int
    substep: int
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    crashed: np.ndarray
    is_cav: np.ndarray
    proposed: np.ndarray  # the CAVs' actions at this policy step, as proposed by the policy
    executed: np.ndarray  # ... and as executed (the supervisor's replacements)

    @property
    def time(self) -> float:
        return self.index * DT

    @property
    def replaced(self) -> np.ndarray:
        return self.proposed != self.executed

    def vehicle_states(self, mark_replaced: bool = True) -> list[dict]:
        """``MergeEnv.vehicle_states()``-like dicts (what ``highway.render_state`` draws)."""
        n_cav = len(self.executed)
        out = []
        for i in range(len(self.x)):
            st = {"kind": "cav" if self.is_cav[i] else "hdv", "x": float(self.x[i]), "y": float(self.y[i]),
                  "heading": float(self.heading[i]), "speed": float(self.speed[i]), "crashed": bool(self.crashed[i])}
            if mark_replaced and i < n_cav and self.replaced[i] and not self.crashed[i]:
                st["color"] = REPLACED_COLOR
            out.append(st)
        return out


def replay_substeps(state, actions, stop_on_time: bool) -> list[tuple]:
    """Replay one policy step on ``state`` (a ``TrafficState``, modified in place): the meta-actions
    once, then up to 3 sub-steps with the early stops of ``dynamics.policy_step``.  Returns the
    (x, y, heading, speed, crashed) arrays after each sub-step."""
    f, k, n, n_cav = state.f, state.k, state.n, state.n_cav
    for i in range(n_cav):
        dyn.apply_meta_action(f, k, i, int(actions[i]))
    gain = np.ones((2, f.shape[1]))
    out = []
    for _ in range(SUBSTEPS):
        dyn.substep(f, k, n, gain)
        out.append((f[dyn.X, :n].copy(), f[dyn.Y, :n].copy(), f[dyn.H, :n].copy(), f[dyn.V, :n].copy(),
                    k[dyn.CRASHED, :n].astype(bool)))
        if dyn.cav_crashed(k, n_cav) or stop_on_time:
            break
    return out


def record_episode(env, act, seed=None, scene=None, n_cav: int | None = None) -> list[SubStep]:
    """Play one episode of ``env`` (a ``MergeEnv``, any backend, with or without supervisor) with
    ``act(obs, info) -> actions`` and return every sub-step.  Raises ``RuntimeError`` if a replayed
    sub-step differs from the environment's own state."""
    obs, info = env.reset(seed=seed, scene=scene, n_cav=n_cav)
    is_cav = env.arrays()[6][: env.n].copy()
    out: list[SubStep] = []
    done = False
    while not done:
        before = env.traffic_state().clone()  # the fast backend returns its live state
        actions = np.asarray(act(obs, info), np.int64)
        obs, _, terminated, truncated, info = env.step(actions)
        done = terminated or truncated
        proposed = np.asarray(info["proposed_actions"]).copy()
        executed = np.asarray(info["executed_actions"]).copy()
        subs = replay_substeps(before, executed, env.steps >= POLICY_STEPS)
        x, y, h, v, _, crashed, _, _ = env.arrays()
        n = env.n
        last = subs[-1]
        if not (np.array_equal(last[0], x[:n]) and np.array_equal(last[1], y[:n]) and np.array_equal(last[2], h[:n])
                and np.array_equal(last[3], v[:n]) and np.array_equal(last[4], crashed[:n])):
            raise RuntimeError(f"sub-step replay of policy step {env.steps} differs from the {env.backend} "
                               "backend's state (a parity bug)")
        for j, (sx, sy, sh, sv, sc) in enumerate(subs):
            out.append(SubStep(len(out) + 1, env.steps, j + 1, sx, sy, sh, sv, sc, is_cav, proposed, executed))
    return out


# --- drawing -------------------------------------------------------------------------------------------
def road_view(lanes: int = 1) -> tuple[dict, tuple[float, float]]:
    """(viewer config, window centre) of the whole road with ``lanes`` through lanes at 3 px/m: x from
    -12 to 532 m (1632 px, a multiple of 16 as video encoders want), from 6 m above the top lane to 6 m
    below the ramp."""
    from repro.sim.highway import MergeViewer

    spec = road.road_spec(lanes)
    scaling = MergeViewer.CONFIG["scaling"]
    x0, x1 = -12.0, 532.0
    y_top = -road.LANE_WIDTH / 2 - 4.0
    y_bottom = max(max(ln.start[1], ln.end[1]) for ln in spec.lanes) + road.LANE_WIDTH / 2 + 4.0
    height = int(np.ceil((y_bottom - y_top) * scaling / 16.0) * 16)
    config = {**MergeViewer.CONFIG, "screen_width": int((x1 - x0) * scaling), "screen_height": height}
    return config, ((x0 + x1) / 2, y_top + height / scaling / 2)


def _viewer(lanes: int):
    from repro.sim.highway import MergeViewer

    config, centre = road_view(lanes)

    class RoadViewer(MergeViewer):
        CONFIG = config
        CENTRE = centre

    return RoadViewer()


def _to_pixels(config: dict, centre, x: float, y: float) -> tuple[int, int]:
    """World (x, y) to the viewer's pixel, as highway-env's ``WorldSurface.pos2pix``."""
    s = config["scaling"]
    ox = centre[0] - config["centering_position"][0] * config["screen_width"] / s
    oy = centre[1] - config["centering_position"][1] * config["screen_height"] / s
    return int((x - ox) * s), int((y - oy) * s)


def caption(sub: SubStep, tn: int | None, title: str = "") -> tuple[str, str]:
    """The two caption lines of a frame: time and step; what the supervisor replaced, and crashes."""
    line1 = f"t = {sub.time:5.2f} s   step {sub.step:3d}/{POLICY_STEPS}   sub-step {sub.substep}/{SUBSTEPS}"
    if title:
        line1 += f"   {title}"
    if tn is None:
        line2 = "no safety supervisor"
    else:
        swaps = [f"CAV {i} {rules.ACTION_NAMES[sub.proposed[i]]} -> {rules.ACTION_NAMES[sub.executed[i]]}"
                 for i in np.flatnonzero(sub.replaced)]
        line2 = f"supervisor T_n = {tn}: " + ("; ".join(swaps) if swaps else "no replacement")
    crashed = [str(i) for i in np.flatnonzero(sub.crashed & sub.is_cav)]
    if crashed:
        line2 += "   CRASHED: CAV " + ", ".join(crashed)
    return line1, line2


def render_frames(substeps: list[SubStep], lanes: int = 1, tn: int | None = None, title: str = "",
                  on_frame=None) -> list[np.ndarray]:
    """One RGB frame (H x W x 3 uint8) per sub-step: highway-env's view of the whole road, CAV numbers
    above the CAVs, and a two-line caption (:func:`caption`) below.  ``on_frame()`` is called after each
    frame (a progress bar)."""
    from PIL import Image, ImageDraw, ImageFont

    from repro.sim.highway import render_state

    config, centre = road_view(lanes)
    viewer = _viewer(lanes)
    font = ImageFont.load_default(size=11)
    frames = []
    try:
        for sub in substeps:
            viewer, road_px = render_state(viewer, sub.vehicle_states(), lanes)
            h, w = road_px.shape[:2]
            img = Image.new("RGB", (w, h + CAPTION_PX), (255, 255, 255))
            img.paste(Image.fromarray(road_px), (0, 0))
            draw = ImageDraw.Draw(img)
            draw.fontmode = "1"  # no anti-aliasing: crisp text in a 256-colour GIF
            for i in np.flatnonzero(sub.is_cav):
                px, py = _to_pixels(config, centre, float(sub.x[i]), float(sub.y[i]))
                if 0 <= px < w:
                    draw.text((px, py - 5), str(i), fill=(0, 0, 0), font=font, anchor="mb")
            for row, text in enumerate(caption(sub, tn, title)):
                draw.text((6, h + 2 + 15 * row), text, fill=(0, 0, 0), font=font)
            frames.append(np.asarray(img))
            if on_frame is not None:
                on_frame()
    finally:
        viewer.close()
    return frames


def indexed_colors(frames: list[np.ndarray]) -> tuple[np.ndarray, bytes]:
    """(frames as palette indices (T, H, W) uint8, the shared RGB palette) for a GIF.  The palette is the
    256 most frequent colours over all frames (ties by colour value); any other colour (anti-aliased
    edges) maps to its nearest palette entry.  One palette for the whole video: Pillow's per-frame
    quantisation costs ~100 ms a frame, this a few ms."""
    keys = [(f[..., 0].astype(np.int32) << 16) | (f[..., 1].astype(np.int32) << 8) | f[..., 2] for f in frames]
    counts: dict[int, int] = {}
    for k in keys:
        u, c = np.unique(k, return_counts=True)
        for key, n in zip(u.tolist(), c.tolist(), strict=True):
            counts[key] = counts.get(key, 0) + n
    seen = np.array(sorted(counts), np.int64)
    ranked = sorted(counts, key=lambda key: (-counts[key], key))[:256]
    pal = np.array([[(c >> 16) & 255, (c >> 8) & 255, c & 255] for c in ranked], np.int64)
    rgb = np.stack([(seen >> 16) & 255, (seen >> 8) & 255, seen & 255], axis=1)
    nearest = ((rgb[:, None, :] - pal[None, :, :]) ** 2).sum(axis=2).argmin(axis=1).astype(np.uint8)
    indexed = np.stack([nearest[np.searchsorted(seen, k)] for k in keys])
    return indexed, pal.astype(np.uint8).tobytes()


def gif_durations(n: int, fps: float) -> list[int]:
    """Frame durations in ms that a GIF can store (whole centiseconds) and that keep the clock: at 15 fps
    70, 70, 60, ... (exactly 200 ms per policy step)."""
    ends = np.round(np.arange(n + 1) * 100.0 / fps)  # frame boundaries in centiseconds
    return [int(d) * 10 for d in np.diff(ends)]


def _write_gif(frames: list[np.ndarray], path, fps: float) -> None:
    """A looping GIF of ``frames`` with one shared palette (:func:`indexed_colors`).  Written with Pillow
    directly: imageio's GIF path quantises every frame on its own, and passing it a palette is quadratic
    in Pillow; imageio writes the MP4s."""
    from PIL import Image

    indexed, palette = indexed_colors(frames)
    images = []
    for ix in indexed:
        im = Image.fromarray(ix)  # 2-D uint8: mode "L", made "P" by the palette
        im.putpalette(palette)
        images.append(im)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], loop=0, optimize=False,
                   duration=gif_durations(len(images), fps))


def write_video(frames: list[np.ndarray], path: Path | str, fps: float = SIM_FREQUENCY) -> Path:
    """Encode ``frames`` at ``fps`` (default: the 15 Hz simulation) into ``path``: ``.gif`` (looping) or
    ``.mp4`` (H.264 through imageio + imageio-ffmpeg).  Written atomically.  A GIF keeps every frame:
    consecutive frames always differ (the caption's clock), so Pillow merges none."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise ValueError(f"video file must end in {' or '.join(VIDEO_FORMATS)}, got {path.name!r}")
    if not frames:
        raise ValueError("no frames to write")
    if suffix == ".gif":
        buf = io.BytesIO()
        _write_gif(frames, buf, fps)
        data = buf.getvalue()
    else:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("writing .mp4 needs imageio-ffmpeg (pip install 'repro[video]'); "
                             "or write a .gif") from None
        import imageio.v3 as iio

        data = iio.imwrite("<bytes>", np.stack(frames), extension=".mp4", plugin="FFMPEG", fps=fps,
                           macro_block_size=16)
    return runs.atomic_write_bytes(path, data)


def episode_video(env, act, path: Path | str, seed=None, scene=None, n_cav: int | None = None,
                  title: str = "", on_frame=None) -> tuple[Path, list[SubStep]]:
    """Record one episode (:func:`record_episode`) and write its video; returns (path, sub-steps)."""
    subs = record_episode(env, act, seed=seed, scene=scene, n_cav=n_cav)
    frames = render_frames(subs, env.lanes, env.tn, title, on_frame)
    return write_video(frames, path), subs
