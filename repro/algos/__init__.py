"""Learning algorithms and the run directory they write.

- ``ma2c``: the paper's baseline (shared, state-split actor-critic with action masking): ``TrainConfig``,
  ``train``;
- ``evaluate``: the episode loop shared by training, evaluation and the final test (``test_run``);
- ``runs``: run ids, config hashes and the files of a run directory (the artifact pipeline's contract);
- ``stats``: bootstrap confidence intervals;
- ``bench``: training-throughput benchmark.
"""
