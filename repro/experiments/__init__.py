"""The paper's experiments as data, and the machinery that makes and checks them.

- ``registry``: one declaration per artifact of the paper's §V (runs needed, how it is drawn);
- ``specs``: ``RunSpec`` (a run's config as hashable data, curriculum parent included, named and identified
  as ``repro.runs`` names run directories) and the budgets;
- ``sweep``: idempotent ``run_one`` and the sweep over local (process pool) or Ray launchers;
- ``cache``: torch-free reading of the run cache, ``INDEX.csv``;
- ``stats``: smoothing, mean +- std over seeds, stratified bootstrap CIs;
- ``paper_numbers``, ``compare``: the paper's numbers and the scorecard docs/reproduction.md;
- ``tolerances``: bounds on our own headline numbers (data/tolerances.toml);
- ``policy_episode``: the recorded test episode behind Fig. 15;
- ``testing``: a fake trainer writing valid run directories, for tests.
"""
