"""Learning algorithms (the run directory they write is the run contract, ``repro.runs``).

- ``config``: every algorithm's config dataclass (torch-free; field docstrings are the CLI help);
- ``trainer``: the training loop of every learning algorithm (run directory, checkpoint and resume,
  evaluation schedule, curriculum parent); an algorithm hands it a learner class;
- ``ma2c``: the paper's baseline (shared, state-split actor-critic with action masking): ``TrainConfig``,
  ``train``, and the A2C loss MAA2C and MAACKTR reuse;
- ``maa2c``, ``mappo`` (+ ``mappo_coded``), ``maacktr`` (+ ``kfac``): the paper's MARL benchmarks (§V-D);
- ``nets``, ``returns``: the pieces the algorithms share (seeded layers, the NumPy acting policy; returns,
  GAE, ValueNorm, per-agent batches);
- ``mpc`` (+ ``mpc_model``): the MPC benchmark, evaluation only (CasADi + IPOPT);
- ``evaluate``: the episode loop shared by training, evaluation and the final test (``test_run``);
- ``stats``: bootstrap confidence intervals;
- ``bench``: training-throughput benchmark.
"""
