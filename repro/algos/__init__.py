"""Learning algorithms (the run directory they write is the run contract, ``repro.runs``).

- ``config``: every algorithm's config dataclass (torch-free; field docstrings are the CLI help);
- ``ma2c``: the paper's baseline (shared, state-split actor-critic with action masking): ``TrainConfig``,
  ``train``, and the training loop the MARL benchmarks share (``train_run``);
- ``maa2c``, ``mappo``, ``maacktr`` (+ ``kfac``): the paper's MARL benchmarks (§V-D);
- ``mpc`` (+ ``mpc_model``): the MPC benchmark, evaluation only (CasADi + IPOPT);
- ``evaluate``: the episode loop shared by training, evaluation and the final test (``test_run``);
- ``stats``: bootstrap confidence intervals;
- ``bench``: training-throughput benchmark.
"""
