"""The state-split actor-critic, its NumPy twin, and masked sampling."""

import numpy as np
import pytest
import torch

from repro.algos.evaluate import policy_generator
from repro.algos.ma2c import ActorCritic, NumpyPolicy
from repro.algos.nets import MASKED_LOGIT


@pytest.fixture(scope="module")
def net():
    return ActorCritic(policy_generator(0, 0))


def test_architecture_is_fig4(net):
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert shapes == {
        "presence.weight": (32, 5), "presence.bias": (32,),
        "positions.weight": (64, 10), "positions.bias": (64,),
        "speeds.weight": (64, 10), "speeds.bias": (64,),
        "trunk.weight": (128, 160), "trunk.bias": (128,),
        "actor.weight": (5, 128), "actor.bias": (5,),
        "critic.weight": (1, 128), "critic.bias": (1,),
    }


def test_state_split_routes_each_feature_group(net):
    """presence <- obs[:, :, 0], positions <- (x, y) of the 5 rows, speeds <- (vx, vy) of the 5 rows."""
    seen = {}

    def keep(name):
        return lambda module, inputs, output: seen.__setitem__(name, inputs[0])

    layers = ("presence", "positions", "speeds", "trunk")
    hooks = [getattr(net, name).register_forward_hook(keep(name)) for name in layers]
    obs = torch.arange(2 * 25, dtype=torch.float32).reshape(2, 5, 5)
    net(obs)
    for h in hooks:
        h.remove()
    assert torch.equal(seen["presence"], obs[:, :, 0])
    assert torch.equal(seen["positions"][0], torch.tensor([1., 2, 6, 7, 11, 12, 16, 17, 21, 22]))
    assert torch.equal(seen["speeds"][0], torch.tensor([3., 4, 8, 9, 13, 14, 18, 19, 23, 24]))
    assert seen["trunk"].shape == (2, 160) and bool((seen["trunk"] >= 0).all())


def test_init_is_seeded_and_leaves_the_global_rng_alone():
    state = torch.random.get_rng_state()
    a = ActorCritic(policy_generator(5, 0)).state_dict()
    b = ActorCritic(policy_generator(5, 0)).state_dict()
    c = ActorCritic(policy_generator(6, 0)).state_dict()
    assert torch.equal(torch.random.get_rng_state(), state)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)
    bound = 1 / np.sqrt(160)
    assert a["trunk.weight"].abs().max() <= bound and a["trunk.weight"].abs().max() > 0.9 * bound


def test_numpy_policy_matches_torch(net):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 5, 5)).astype(np.float32)
    mask = rng.random((64, 5)) < 0.6
    mask[:, 1] = True
    ref, _ = net(torch.from_numpy(obs), torch.from_numpy(mask))
    ours = NumpyPolicy(net).logits(obs, mask)
    assert np.allclose(ours[mask], ref.detach().numpy()[mask], atol=1e-5)
    assert np.all(ours[~mask] == MASKED_LOGIT) and torch.all(ref[torch.from_numpy(~mask)] == MASKED_LOGIT)


def test_masked_actions_get_exactly_zero_probability(net):
    rng = np.random.default_rng(1)
    obs = torch.from_numpy(rng.normal(size=(256, 5, 5)).astype(np.float32))
    mask = torch.from_numpy(rng.random((256, 5)) < 0.5)
    mask[torch.arange(256), torch.from_numpy(rng.integers(0, 5, 256))] = True
    logits, _ = net(obs, mask)
    p = torch.softmax(logits, -1)
    assert torch.all(p[~mask] == 0) and torch.allclose(p.sum(-1), torch.ones(256))


def test_sampler_never_returns_an_invalid_action(net):
    """Many random masks (at least one valid action each), many uniforms including the edges."""
    policy = NumpyPolicy(net)
    rng = np.random.default_rng(2)
    gen = torch.Generator().manual_seed(3)
    for _ in range(2000):
        n = int(rng.integers(1, 7))
        obs = rng.normal(size=(n, 5, 5)).astype(np.float32) * rng.choice([0.1, 1.0, 100.0])
        mask = rng.random((n, 5)) < rng.random()
        mask[np.arange(n), rng.integers(0, 5, n)] = True
        u = torch.rand(n, generator=gen, dtype=torch.float64).numpy()
        u[rng.random(n) < 0.1] = 0.0
        u[rng.random(n) < 0.1] = np.nextafter(1.0, 0.0)
        a = policy.act(obs, mask, u)
        assert a.shape == (n,) and a.dtype == np.int64
        assert np.all(mask[np.arange(n), a]), (mask, a)


def test_sampler_follows_the_masked_softmax(net):
    policy = NumpyPolicy(net)
    obs = np.random.default_rng(4).normal(size=(1, 5, 5)).astype(np.float32)
    mask = np.array([[False, True, True, True, False]])
    p = torch.softmax(torch.from_numpy(policy.logits(obs, mask)), -1).numpy()[0]
    u = torch.rand(20000, generator=torch.Generator().manual_seed(0), dtype=torch.float64).numpy()
    counts = np.bincount([policy.act(obs, mask, u[i:i + 1])[0] for i in range(u.size)], minlength=5)
    assert counts[0] == counts[4] == 0
    assert np.allclose(counts / u.size, p, atol=0.015)
    # inverse CDF: the action is a monotone function of u
    a = [policy.act(obs, mask, np.array([x]))[0] for x in np.linspace(0, 1 - 1e-12, 50)]
    assert a == sorted(a)


def test_multi_lane_network_is_sized_from_the_observation(tmp_path):
    """N = 8 observed vehicles (two through lanes): presence 8 -> 32, positions 16 -> 64, speeds 16 -> 64."""
    from repro.algos.config import TrainConfig
    from repro.algos.ma2c import load_policy
    from repro.algos.trainer import init_network

    big = init_network(TrainConfig(lanes=2), ActorCritic)
    shapes = {k: tuple(v.shape) for k, v in big.state_dict().items()}
    assert (shapes["presence.weight"], shapes["positions.weight"], shapes["speeds.weight"]) == \
        ((32, 8), (64, 16), (64, 16))
    assert shapes["trunk.weight"] == (128, 160)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(16, 8, 5)).astype(np.float32)
    mask = np.ones((16, 5), bool)
    ref, _ = big(torch.from_numpy(obs), torch.from_numpy(mask))
    assert np.allclose(NumpyPolicy(big).logits(obs, mask), ref.detach().numpy(), atol=1e-5)
    torch.save(big.state_dict(), tmp_path / "model.pt")
    assert np.allclose(load_policy(tmp_path / "model.pt").logits(obs, mask), ref.detach().numpy(), atol=1e-5)
    small = init_network(TrainConfig(), ActorCritic)  # one through lane: the same draws as before the field existed
    assert all(torch.equal(a, b) for a, b in zip(small.state_dict().values(),
                                                  ActorCritic(policy_generator(0, 0)).state_dict().values(),
                                                  strict=True))


def test_linear_draws_what_skip_init_and_uniform_draw():
    """The layers' init is the one every cached run was trained from: skip_init, then U(+-1/sqrt(fan_in)) for the
    weight and then the bias from the generator."""
    from repro.algos.nets import linear

    ref = torch.nn.utils.skip_init(torch.nn.Linear, 10, 64)
    g = policy_generator(3, 0)
    with torch.no_grad():
        ref.weight.uniform_(-1 / np.sqrt(10), 1 / np.sqrt(10), generator=g)
        ref.bias.uniform_(-1 / np.sqrt(10), 1 / np.sqrt(10), generator=g)
    ours = linear(10, 64, policy_generator(3, 0))
    assert [n for n, _ in ours.named_parameters()] == ["weight", "bias"]
    assert all(p.requires_grad and p.device.type == "cpu" and p.dtype == torch.float32 for p in ours.parameters())
    assert torch.equal(ours.weight, ref.weight) and torch.equal(ours.bias, ref.bias)
