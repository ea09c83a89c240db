"""The paper's experiments as data, and the machinery that makes and checks them.

- ``registry``: one declaration per artifact of the paper's §V (runs needed, how it is drawn);
- ``specs``: ``RunSpec`` (a run's config as hashable data, curriculum parent included, named and identified
  as ``repro.runs`` names run directories) and the budgets;
- ``sweep``: idempotent ``run_one`` and the sweep over local (process pool) or Ray launchers;
- ``cache``: torch-free reading of the run cache, ``INDEX.csv``, the run directories no artifact declares;
- ``results``: the numbers behind every figure and table, from the run cache;
- ``stats`` (+ ``bootstrap_kernel``, its compiled inner loop), ``aggregate``: smoothing, mean +- std over
  seeds, bootstrap CIs; rliable-style aggregates (IQM, probability of improvement);
- ``paper_numbers``, ``compare``, ``claims``: the paper's numbers, the scorecard docs/reproduction.md, the
  claims ledger (DECISIONS.md §7);
- ``tolerances``: bounds on our own headline numbers (data/tolerances.toml);
- ``retest``: re-testing cached runs with the current code; ``decision_time``: Table II's decision time;
- ``replay``, ``policy_episode``, ``horizon_swap``: a cached run's policy driving an episode again, the
  recorded episode behind Fig. 15, a policy tested under another supervisor horizon;
- ``export``: the cache in marl-eval's layout; ``migrate``: one-off migrations of the run-file layout;
  ``errors``: the layer's one-line user errors.

The fake trainer that writes valid run directories for the tests lives in tests/helpers/.
"""
