"""Learning algorithms and the run directory they write.

- ``config``: every algorithm's config dataclass (torch-free; field docstrings are the CLI help);
- ``ma2c``: the paper's baseline (shared, state-split actor-critic with action masking): ``TrainConfig``,
  ``train``, and the training loop the MARL benchmarks share (``train_run``);
- ``maa2c``, ``mappo``, ``maacktr`` (+ ``kfac``): the paper's MARL benchmarks (§V-D);
- ``mpc`` (+ ``mpc_model``): the MPC benchmark, evaluation only (CasADi + IPOPT);
- ``evaluate``: the episode loop shared by training, evaluation and the final test (``test_run``);
- ``runs``: run ids, config hashes and the files of a run directory (the artifact pipeline's contract);
- ``stats``: bootstrap confidence intervals;
- ``bench``: training-throughput benchmark.
"""
