"""The merge task in the MARL ecosystem (issue 30, docs/interop.md).

- :mod:`repro.interop.merge_task`: the merge scenario as a BenchMARL task (``MergeTask``: mode, lanes, reward,
  tn as parameters) on our PettingZoo ParallelEnv, agents padded to the density's largest CAV count and masked
  the TorchRL way (``use_mask``).  Imports BenchMARL and TorchRL: needs ``pip install -e ".[interop]"``.
- :mod:`repro.interop.benchmarl_mappo`: the training entry ``repro train --algo benchmarl-mappo`` (BenchMARL's
  MAPPO with its own defaults) whose result is a normal run directory, tested by our protocol; it imports the
  library only to train, so its cached runs are tested, tabulated and drawn without the extra.
- :mod:`repro.interop.policy`: the trained actor as our ``act(obs, mask, uniforms)`` policy (torch only).
"""
