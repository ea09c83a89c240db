"""Episode videos: the sub-step replay equals the environment, one frame per sub-step, replacements marked."""

import numpy as np
import pytest
from PIL import Image

from repro.envs import make_env
from repro.scenario import CAV_COLOR, HDV_COLOR, rgb255
from repro.sim import rules, video
from repro.sim.env import POLICY_STEPS, SUBSTEPS
from repro.sim.rollout import actor
from repro.sim.scene import Scene, cav, hdv

# the pictures' colours (the figures' too), not highway-env's own (CAVs green, HDVs blue: the other way round)
CAV_RGB, HDV_RGB = rgb255(CAV_COLOR), rgb255(HDV_COLOR)


def test_replay_covers_every_substep_of_an_episode():
    env = make_env("medium", backend="fast")
    subs = video.record_episode(env, actor("random", 4), seed=4)
    assert [s.index for s in subs] == list(range(1, len(subs) + 1))
    # 3 sub-steps per policy step, 1 in the 100th (the fork's early break) or fewer at a crash
    per_step = np.bincount([s.step for s in subs])[1:]
    assert len(per_step) == env.steps and (per_step[:-1] == SUBSTEPS).all()
    crashed = bool(subs[-1].crashed[: env.n_cav].any())
    assert per_step[-1] == 1 if env.steps == POLICY_STEPS and not crashed else 1 <= per_step[-1] <= SUBSTEPS
    assert subs[-1].time == pytest.approx(len(subs) / 15)
    # the last sub-step is the env's state (record_episode checks every step; here the final one again)
    x, y = env.arrays()[:2]
    assert subs[-1].x.tolist() == x[: env.n].tolist() and subs[-1].y.tolist() == y[: env.n].tolist()
    # sub-steps move the vehicles in between
    assert subs[0].x[0] != subs[1].x[0] != subs[2].x[0]


def test_both_backends_give_the_same_substeps():
    subs = [video.record_episode(make_env("hard", backend=b, tn=8), actor("random", 2), seed=2)
            for b in ("fast", "highway")]
    assert len(subs[0]) == len(subs[1])
    for a, b in zip(*subs, strict=True):
        assert a.x.tolist() == b.x.tolist() and a.heading.tolist() == b.heading.tolist()
        assert a.executed.tolist() == b.executed.tolist()


def test_a_replay_that_differs_from_the_env_is_refused(monkeypatch):
    env = make_env("easy", backend="fast")
    real = video.replay_substeps

    def off_by_a_hair(state, actions, stop_on_time):
        out = real(state, actions, stop_on_time)
        out[-1][0][0] += 1e-9
        return out

    monkeypatch.setattr(video, "replay_substeps", off_by_a_hair)
    with pytest.raises(RuntimeError, match="parity"):
        video.record_episode(env, actor("idle", 0), seed=0)


def _substep(proposed, executed, crashed=(False, False)):
    # CAV 0 at x = 100 on the through lane, CAV 1 at x = 200, an HDV at x = 300
    return video.SubStep(1, 1, 1, np.array([100.0, 200.0, 300.0]), np.zeros(3), np.zeros(3), np.full(3, 25.0),
                         np.array([*crashed, False]), np.array([True, True, False]), np.array(proposed),
                         np.array(executed))


def test_replaced_cavs_are_orange_and_named_in_the_caption():
    sub = _substep([rules.FASTER, rules.IDLE], [rules.SLOWER, rules.IDLE])
    config, centre = video.road_view(1)
    frame = video.render_frames([sub], 1, tn=8)[0]
    assert frame.shape == (config["screen_height"] + video.CAPTION_PX, 1632, 3)
    assert frame.shape[0] % 16 == 0 and frame.shape[1] % 16 == 0  # what H.264 encoders want
    px = [video._to_pixels(config, centre, x, 0.0) for x in (100.0, 200.0, 300.0)]
    assert [tuple(frame[py, p]) for p, py in px] == [video.REPLACED_COLOR, CAV_RGB, HDV_RGB]
    assert video.caption(sub, 8)[1] == "supervisor T_n = 8: CAV 0 FASTER -> SLOWER"
    assert video.caption(_substep([1, 1], [1, 1]), 8)[1] == "supervisor T_n = 8: no replacement"
    assert video.caption(_substep([1, 1], [1, 1], (False, True)), None)[1] == "no safety supervisor   CRASHED: CAV 1"
    # a crashed CAV stays red even when its action was replaced
    crashed = video.render_frames([_substep([3, 1], [4, 1], (True, False))], 1, tn=8)[0]
    assert tuple(crashed[px[0][1], px[0][0]]) == (255, 100, 100)


def test_two_lane_view_shows_the_whole_road():
    config, centre = video.road_view(2)
    assert config["screen_width"] == 1632 and config["screen_height"] % 16 == 0
    _, y_ramp = video._to_pixels(config, centre, 0.0, 14.5)
    assert 0 < y_ramp < config["screen_height"]
    assert video._to_pixels(config, centre, -12.0, 0.0)[0] == 0


def test_gif_keeps_every_frame_and_the_clock(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 4, (16, 32, 3), dtype=np.uint8) * 60 for _ in range(7)]  # 64 colours
    path = video.write_video(frames, tmp_path / "a.gif")
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary file left
    im = Image.open(path)
    assert im.n_frames == 7
    durations = []
    for k in range(7):
        im.seek(k)
        durations.append(im.info["duration"])
        assert (np.asarray(im.convert("RGB")) == frames[k]).all()
    assert durations == [70, 60, 70, 70, 60, 70, 70] == video.gif_durations(7, 15)
    assert sum(video.gif_durations(298, 15)) == 19870  # 298 sub-steps of 1/15 s, to the centisecond


def test_more_than_256_colours_map_to_the_nearest():
    # 256 colours twice each (the palette), 44 once each (mapped to their nearest palette colour)
    common = np.stack([np.arange(256), np.zeros(256), np.full(256, 200)], axis=1)
    rare = np.stack([np.arange(44) * 5 + 2, np.full(44, 9), np.full(44, 190)], axis=1)
    frame = np.concatenate([common, common, rare]).astype(np.uint8)[None]
    indexed, palette = video.indexed_colors([frame])
    pal = np.frombuffer(palette, np.uint8).reshape(-1, 3).astype(int)
    assert sorted(map(tuple, pal)) == sorted(map(tuple, common))
    back = pal[indexed[0, 0]]
    assert (back[:512] == frame[0, :512]).all()
    nearest = [pal[((pal - c) ** 2).sum(axis=1).argmin()] for c in rare]
    assert (back[512:] == np.array(nearest)).all()


def test_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v3 as iio

    frames = [np.full((32, 48, 3), 10 * k, np.uint8) for k in range(5)]
    path = video.write_video(frames, tmp_path / "a.mp4")
    assert iio.imread(path, plugin="FFMPEG", index=None).shape[0] == 5


def test_bad_video_names():
    with pytest.raises(ValueError, match=".gif or .mp4"):
        video.write_video([np.zeros((2, 2, 3), np.uint8)], "x.avi")
    with pytest.raises(ValueError, match="no frames"):
        video.write_video([], "x.gif")


def test_episode_video_of_a_hand_built_scene(tmp_path):
    # a ramp CAV at 30 m/s heading for the obstacle: the episode ends at the crash, the video with it
    scene = Scene((cav(("b", "c", 1), 80.0, 30.0, 30.0), hdv(("a", "b", 0), 100.0, 25.0)))
    env = make_env("easy", backend="fast")
    path, subs = video.episode_video(env, actor("idle", 0), tmp_path / "crash.gif", scene=scene)
    assert subs[-1].crashed[0] and Image.open(path).n_frames == len(subs) == 3 * (env.steps - 1) + subs[-1].substep
