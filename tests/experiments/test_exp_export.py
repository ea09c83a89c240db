"""``repro export marl-eval``: the committed cache in marl-eval's raw-data layout.

marl-eval (id-marl-eval 0.0.4) pins pandas 1.4.4 and cannot be installed beside our pinned pandas, so the file
is checked against the layout marl-eval's README documents ("Data Structure for Raw Experiment data", and the
conditions its ``DiagnoseData`` checks): environment -> task -> algorithm -> run -> ``step_<i>`` entries
(``step_count``: int, each metric a list of numbers, one per evaluation episode) and ``absolute_metrics`` (1 or
10 x as many values as a step's); no comma in an algorithm name (its probability-of-improvement plots split on
commas); every run of an algorithm with the same metrics.  And against the run files it was made from.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from repro.cli import main
from repro.experiments import export
from repro.experiments.cache import Cache

DATA = Path(__file__).resolve().parents[2] / "data"
STEP = re.compile(r"step_(\d+)")


def check_marl_eval_layout(data: dict) -> int:
    """Assert ``data`` has marl-eval's raw-data layout; return the number of runs."""
    n_runs = 0
    assert isinstance(data, dict) and data, "one environment at least"
    for env, tasks in data.items():
        assert isinstance(env, str) and isinstance(tasks, dict) and tasks
        for task, algos in tasks.items():
            assert isinstance(task, str) and isinstance(algos, dict) and algos
            for algo, algo_runs in algos.items():
                assert "," not in algo, f"{algo}: marl-eval splits algorithm names on commas"
                assert isinstance(algo_runs, dict) and algo_runs
                metric_sets = set()
                for run_key, entry in algo_runs.items():
                    n_runs += 1
                    assert export.ABSOLUTE in entry, f"{env}/{task}/{algo}/{run_key}: no absolute_metrics"
                    steps = sorted((int(STEP.fullmatch(k).group(1)), k) for k in entry if k != export.ABSOLUTE)
                    assert len(steps) == len(entry) - 1, f"{run_key}: keys other than step_<i>: {list(entry)}"
                    assert [i for i, _ in steps] == list(range(1, len(steps) + 1))
                    counts = []
                    for _, key in steps:
                        step = entry[key]
                        assert isinstance(step["step_count"], int) and step["step_count"] > 0
                        counts.append(step["step_count"])
                        metrics = {k: v for k, v in step.items() if k != "step_count"}
                        metric_sets.add(frozenset(metrics))
                        lengths = {len(v) for v in metrics.values()}
                        assert len(lengths) == 1 and lengths.pop() >= 1
                        assert all(isinstance(x, float | int) and np.isfinite(x) for v in metrics.values() for x in v)
                    assert counts == sorted(counts), f"{run_key}: step_count decreases"
                    absolute = entry[export.ABSOLUTE]
                    metric_sets.add(frozenset(absolute))
                    per_step = len(next(v for k, v in entry[steps[0][1]].items() if k != "step_count")) if steps \
                        else None
                    for values in absolute.values():
                        assert values and all(np.isfinite(x) for x in values)
                        assert per_step is None or len(values) in (1, 10 * per_step)
                assert len(metric_sets) == 1, f"{algo}: runs or steps with different metrics"
    return n_runs


def test_export_artifact_from_committed_cache(tmp_path, capsys):
    """tableS3's 36 complete runs (MAPPO and MAACKTR, coded and standard): the layout, and every number from the
    run files (evaluations, environment steps from the training log, the final test)."""
    out = tmp_path / "tableS3.json"
    assert main(["export", "marl-eval", str(out), "--artifact", "tableS3", "--data-dir", str(DATA),
                 "--no-progress"]) == 0
    assert f"{out}: 36 runs" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert check_marl_eval_layout(data) == 36
    tasks = data[export.ENVIRONMENT]
    assert set(tasks) == {"easy", "medium", "hard"}
    assert set(tasks["hard"]) == {"mappo-global-wc200", "mappo-global-wc200-standard", "maacktr-global-wc200",
                                  "maacktr-global-wc200-standard"}
    assert set(tasks["hard"]["mappo-global-wc200-standard"]) == {"seed_0", "seed_2000", "seed_2021"}

    record = next(r for r in Cache(DATA).records.values()
                  if r.config["algo"] == "mappo" and r.config["mode"] == "hard" and r.config["seed"] == 2000
                  and r.config.get("variant") == "standard")
    entry = tasks["hard"]["mappo-global-wc200-standard"]["seed_2000"]
    evals, test = record.evals(), record.test_episodes()
    steps = record.train_log(["steps"])["steps"].to_numpy()
    assert len(entry) - 1 == evals["train_episode"].nunique() == 100
    last = entry["step_100"]
    assert last["step_count"] == int(steps.sum()) and entry["step_1"]["step_count"] == int(steps[:200].sum())
    final = evals[evals["train_episode"] == 20000]
    assert last["return"] == pytest.approx(final["return"].tolist(), abs=0)
    assert last["collision"] == final["crashed"].astype(float).tolist()
    assert entry[export.ABSOLUTE]["return"] == pytest.approx(test["return"].tolist(), abs=0)
    assert entry[export.ABSOLUTE]["avg_speed"] == pytest.approx(test["avg_speed"].tolist(), abs=0)
    assert len(entry[export.ABSOLUTE]["merged"]) == 30


def test_export_names_and_keys():
    """Algorithm = the run name without density and seed (hyphenated algorithms too); runs by seed, and
    a second run with the same key gets its config hash."""
    records = [r for r in Cache(DATA).records.values() if r.config["algo"] in ("ma2c", "mpc")]
    names = {(export.task_name(r.config), export.algorithm_name(r)) for r in records}
    assert ("hard", "ma2c-local-wc200-tn8-cur") in names
    assert ("medium_lanes2", "ma2c-local-wc200-tn8") in names
    assert ("easy", "mpc-global-wc200") in names

    class Fake:
        def __init__(self, name, run_id, **config):
            self.manifest, self.run_id, self.config = {"name": name, "config_hash": run_id[-8:]}, run_id, config

    fake = Fake("benchmarl-mappo-hard-global-wc200-s2000", "benchmarl-mappo-hard-global-wc200-s2000-0123abcd",
                algo="benchmarl-mappo", mode="hard", seed=2000)
    assert export.algorithm_name(fake) == "benchmarl-mappo-global-wc200"
    twice = [r for r in records if r.config["algo"] == "mpc"][:1] * 2
    data = export.marl_eval_dict(twice)
    (algo_runs,) = (a for t in data[export.ENVIRONMENT].values() for a in t.values())
    assert len(algo_runs) == 2 and sorted(algo_runs)[0] == "seed_0"


def test_export_skips_incomplete_and_rejects_bad_input(tmp_path, capsys):
    assert export.marl_eval_dict([]) == {export.ENVIRONMENT: {}}
    code = main(["export", "marl-eval", str(tmp_path / "no" / "x.json"), "--data-dir", str(DATA)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and "does not exist" in err[0]
    code = main(["export", "marl-eval", str(tmp_path / "x.json"), "--artifact", "fig99", "--data-dir", str(DATA)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unknown artifact" in err[0]


@pytest.mark.slow
def test_export_every_cached_run(tmp_path):
    """The whole committed cache: every complete run, in the layout."""
    path, n = export.export_marl_eval(tmp_path / "all.json", DATA)
    complete = sum(r.status == "complete" for r in Cache(DATA).records.values())
    assert n == complete == check_marl_eval_layout(json.loads(path.read_text()))
