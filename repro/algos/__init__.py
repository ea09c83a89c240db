"""Learning algorithms (the run directory they write is the run contract, ``repro.runs``).

- ``config``: every algorithm's config dataclass (torch-free; field docstrings are the CLI help);
- ``trainer``: the training loop of every learning algorithm (run directory, checkpoint and resume,
  evaluation schedule, curriculum parent); an algorithm hands it a learner class;
- ``ma2c``: the paper's baseline (shared, state-split actor-critic with action masking): ``TrainConfig``,
  ``train``, ``load_policy``;
- ``maa2c``, ``mappo`` (+ ``mappo_coded``), ``maacktr`` (+ ``kfac``): the paper's MARL benchmarks (§V-D);
- ``nets``, ``losses``, ``returns``: the pieces the algorithms share (seeded layers, the NumPy acting policy;
  the A2C and PPO-clip losses; returns, GAE, ValueNorm, per-agent and all-agent batches);
- ``mpc`` (+ ``mpc_model``): the MPC benchmark, evaluation only (CasADi + IPOPT);
- ``evaluate``: the episode loop shared by training, evaluation and the final test (``test_run``; the protocol's
  episodes, streams and summary are the torch-free ``repro.protocol``'s);
- ``stats``: bootstrap confidence intervals;
- ``bench``: training-throughput benchmark.

Each algorithm is reached through its row of ``repro.algorithms`` (config class, entry points, capabilities).
"""
