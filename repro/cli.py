"""``repro``: train, evaluate, sweep, draw the paper's figures and tables, benchmark.

Every command reads its options from config dataclasses or plain arguments and calls into the package;
heavy imports (torch, numba kernels) happen inside the commands so ``repro figure`` stays fast.

Exit codes: 0 success; 1 a check that failed (a band violated, a run of a sweep failed, a re-test that
differs from the cache); 2 bad input or a damaged file (one line ``error: ...`` naming it and the fix);
130 interrupted (one line saying what was saved).  The run cache is found as ``repro.paths`` says
(``--data-dir``, ``$REPRO_DATA_DIR``, the checkout's ``data/``).
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import json
import sys
from collections.abc import Callable
from pathlib import Path

import typer
from rich.console import Console

from repro import __version__, algorithms, paths
from repro.algos.config import CONFIGS
from repro.config import union_options
from repro.experiments.registry import T_N
from repro.scenario import SUBSTEPS, TN_MAX

try:  # typer >= 0.24 vendors click
    from typer._click.exceptions import UsageError
except ImportError:  # pragma: no cover
    from click import UsageError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Reproduction suite for Chen et al. (IEEE T-ITS 2023): MARL on-ramp merging.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks: simulator, supervisor, training speed.")
app.add_typer(bench_app, name="bench")
cache_app = typer.Typer(no_args_is_help=True, help="The run cache: check it against the run contract.")
app.add_typer(cache_app, name="cache")
export_app = typer.Typer(no_args_is_help=True, help="Export cached runs for other tools (marl-eval).")
app.add_typer(export_app, name="export")
console = Console()
err = Console(stderr=True)
# The interpreter's collections at exit walk every object left (matplotlib's, pandas', torch's): 0.3-0.5 s of a
# figure command. Frozen, they are skipped; the memory goes back to the OS with the process all the same.
atexit.register(gc.freeze)


class InputError(Exception):
    """Bad user input: reported on one line, exit code 2."""


class Interrupted(Exception):
    """Ctrl-C, with what was saved: reported on one line, exit code 130."""


@contextlib.contextmanager
def _on_interrupt(saved: Callable[[], str]):
    """Turn Ctrl-C inside the block into :class:`Interrupted` with the message ``saved()``."""
    try:
        yield
    except KeyboardInterrupt:
        raise Interrupted(saved()) from None


TN_RANGE = f"an integer 1 to {TN_MAX} (the longest horizon the supervisor supports)"


def horizon(text: str | None, none_ok: bool = True) -> int | None:
    """A supervisor horizon T_n given on the command line: an integer 1..TN_MAX, or 'none' (off) when
    ``none_ok``; checked when the command line is parsed (``typer.BadParameter`` names the option)."""
    if text is None:
        return None
    t = str(text).strip().lower()
    if none_ok and t == "none":
        return None
    if not t.isdigit() or not 1 <= int(t) <= TN_MAX:
        raise typer.BadParameter(f"takes {TN_RANGE}" + (" or 'none'" if none_ok else "") + f", got {text!r}")
    return int(t)


def _horizons(text: str, none_ok: bool = True) -> list[int | None]:
    """A comma list of --tn values (each checked as :func:`horizon` checks one)."""
    out = [horizon(t, none_ok) for t in str(text).split(",") if t.strip()]
    if not out:
        raise typer.BadParameter(f"takes a comma list of horizons, got {text!r}")
    return out


def _horizon_option(default, text: str) -> typer.Option:
    return typer.Option(default, "--tn", callback=lambda v: "run" if v is None else horizon(v), help=text)


NOTHING_HALF_WRITTEN = "nothing is half-written (every file is written atomically)"
DATA_DIR_HELP = "Run cache (default: $REPRO_DATA_DIR, else the checkout's data/)."


def _out(text: str, to: Console | None = None) -> None:
    """One line of output as is (no wrapping, markup or highlighting: paths and numbers stay copyable)."""
    (to or console).print(text, highlight=False, markup=False, soft_wrap=True)


def _print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=None) + "\n")


def _version(value: bool) -> None:
    if value:
        _out(f"repro {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    pass  # the app's help says what repro is; this callback only adds --version


def _artifacts(kind: str | None = None) -> str:
    """The declared artifact ids (of one kind), for the help texts."""
    from repro.experiments import registry

    return ", ".join(a.id for a in registry.ARTIFACTS.values() if kind in (None, a.kind))


def _algo_help() -> str:
    """``--algo``'s help, from the algorithm table (a plugin's row included)."""
    def names(keep):
        return ", ".join(f"{n} ({a.label})" for n, a in algorithms.ALGORITHMS.items() if a.learns and keep(a))

    return (f"Learning algorithm: {names(lambda a: a.supervised)} (the paper's baseline, the only one with the "
            f"supervisor --tn); the paper's MARL benchmarks {names(lambda a: a.benchmark is not None)} (global "
            f"reward, no masking); others: {names(lambda a: not a.supervised and a.benchmark is None)} (an "
            "algorithm of another library needs its extra, docs/interop.md).")


# help of a train option whose meaning differs between the algorithms' configs, or whose values the CLI spells
TRAIN_HELP = {"lr": "Learning rate: RMSprop's (ma2c, maa2c), mappo's actor's (Adam; coded: RMSprop) or K-FAC's "
                    "(maacktr).",
              "variant": "Benchmark implementation (mappo, maacktr): standard (the published algorithm: MAPPO of Yu "
                         "et al. 2022, K-FAC at lr 0.25; the default) or coded (the authors' code, as in the runs "
                         "cached before the variants existed).",
              "tn": f"Safety-supervisor horizon T_n in policy steps: {TN_RANGE} (omit it for no supervisor; "
                    "ma2c only).",
              "w_c": "Collision penalty weight w_c of the reward: a number >= 0.",
              "w_l": "Lane-change cost weight w_l of the reward, >= 0 (r_l = -1 per executed valid lane change); "
                     "omit it for the scenario's: 0 with 1 through lane, 2 with 2.",
              "init_from": "Curriculum: run directory of a finished parent run (same algorithm) whose final weights "
                           "initialise this one (omit it to start from scratch)."}


@app.command()
@union_options(CONFIGS, aliases={"w_c": ["--wc", "--w-c"], "tn": ["--tn"]}, helps=TRAIN_HELP,
               key_help=_algo_help())
def train(cfg, run_dir: Path = typer.Option(None, "--run-dir", help="Run directory (default: runs/<run id> in "
                                                                    "the checkout).")):
    """Train MA2C (the paper's baseline, optionally with the safety supervisor) or a MARL benchmark (MAA2C,
    MAPPO, MAACKTR); resumes an interrupted run from its last checkpoint (every --eval-every episodes)."""
    from repro import algorithms, runs

    if cfg.w_c < 0:
        raise InputError(f"--wc must be >= 0 (the collision penalty weight), got {cfg.w_c:g}")
    run_dir = _out_path(run_dir, "--run-dir", is_dir=True) or paths.local("runs") / runs.run_id(cfg)
    if runs.read_own_manifest(run_dir, cfg) is not None and runs.is_trained(run_dir):
        _out(f"already complete: {run_dir} ({cfg.episodes} episodes); nothing to train")
        return
    with _on_interrupt(lambda: _train_saved(run_dir, cfg)):
        out = algorithms.get(cfg.algo).train_entry()(cfg, run_dir, progress=True)
    _out(f"trained: {out}")


def _train_saved(run_dir: Path, cfg) -> str:
    from repro import runs
    from repro.errors import DamagedFileError

    try:  # the checkpoint itself: the manifest is written just after it
        done = runs.torch_load(run_dir / runs.CHECKPOINT, "")["episodes_done"]
    except (FileNotFoundError, KeyError, TypeError, DamagedFileError):
        done = 0
    if done:
        return (f"{run_dir} keeps its checkpoint at episode {done} of {cfg.episodes}; the same command resumes "
                "from there")
    return f"nothing saved before the first checkpoint of {run_dir}; the same command starts it over"


@app.command("eval")
def eval_(run: Path = typer.Argument(..., help="Run directory of a trained run."),
          progress: bool = typer.Option(True, help="Show a progress bar."),
          force: bool = typer.Option(False, "--force", help="Re-test a run that has a test.json already (rewrites "
                                                            "test.csv and test.json)."),
          tn: str = _horizon_option(None, f"Test under this supervisor horizon instead of the run's own: "
                                          f"{TN_RANGE}, or 'none' (off); prints the summary, writes nothing."),
          supervisor_mode: str = typer.Option(None, "--supervisor-mode",
                                              help="With --tn: the supervisor tested, paper (Algorithm 1) or "
                                                   "legacy (the authors' code, docs/supervisor.md); default the "
                                                   "run's own, paper for a run trained without one."),
          test_set: str = typer.Option("paper", "--test-set",
                                       help="paper (the paper's 30 episodes: test.csv, test.json) or power (the "
                                            "high-power set of DECISIONS.md §2: 500 more episodes, seeds 10^6 + "
                                            "20 k, 200 for the MPC; test_power.csv, resumes where it stopped).")):
    """Final test of a trained run: 30 episodes (seeds 0..580 step 20); writes test.csv and test.json.  A run
    tested already returns its cached test.json (says so; --force re-tests)."""
    from repro import runs
    from repro.algos import evaluate

    if test_set not in ("paper", "power"):
        raise InputError(f"--test-set takes paper or power, got {test_set!r}")
    manifest = _run_manifest(run)
    if not runs.is_trained(run):
        holder = runs.lock_holder(run)
        if holder is not None:
            raise InputError(f"{run} is being trained by process {holder} (episode {manifest.get('episodes_done', 0)}"
                             f" of {manifest.get('config', {}).get('episodes', '?')}): test it when its training "
                             "has finished")
        raise InputError(f"{run}: training unfinished (manifest status {manifest.get('status')!r}, episode "
                         f"{manifest.get('episodes_done', 0)}): the same repro train command resumes it")
    runs.check_model(run)
    if supervisor_mode is not None and tn == "run":
        raise InputError("--supervisor-mode needs --tn (the horizon to test under)")
    from repro.scenario import SUPERVISOR_MODES

    if supervisor_mode is not None and supervisor_mode not in SUPERVISOR_MODES:
        raise InputError(f"--supervisor-mode takes {' or '.join(SUPERVISOR_MODES)}, got {supervisor_mode!r}")
    if test_set == "power":
        if tn != "run":
            raise InputError("--test-set power plays the run's own supervisor setting: drop --tn")
        cached = (run / runs.POWER_CSV).exists() and not force
        with _on_interrupt(lambda: f"{run / runs.POWER_PARTIAL_CSV} keeps the finished chunks; the same command "
                                   "resumes from there"):
            summary = evaluate.power_test_run(run, progress=progress, force=force)
        if cached:
            _out(f"cached result: {run / runs.POWER_CSV} (--force re-tests)", err)
        _print_json(summary)
        return
    if tn != "run":
        from repro.experiments.horizon_swap import evaluate_with_horizon

        with _on_interrupt(lambda: "nothing written (--tn writes nothing)"):
            summary = evaluate_with_horizon(run, tn, supervisor_mode)
    elif runs.is_complete(run) and not force:
        runs.read_run_csv(run, runs.TEST_CSV, manifest)  # the cached result's episodes as their contract says
        summary = runs.read_test_summary(run)
        _out(f"cached result: {run / runs.TEST_JSON} (--force re-tests)", err)
    else:
        with _on_interrupt(lambda: f"nothing written to {run} (test.csv and test.json are written after the last "
                                   "episode)"):
            summary = evaluate.test_run(run, progress=progress, force=force)
    _print_json(summary)


def _run_manifest(run: Path) -> dict:
    from repro import runs

    if not run.exists():
        raise InputError(f"{run} is not a run directory (no such directory)")
    if not run.is_dir():
        raise InputError(f"{run} is not a run directory (a file)")
    manifest = runs.read_manifest(run)
    if manifest is None:
        raise InputError(f"{run} is not a run directory (no manifest.json)")
    return manifest


@app.command()
def sweep(artifact: str = typer.Argument(..., help=f"Artifact id, a comma list of them, or all: {_artifacts()}."),
          budget: str = typer.Option("full", help="full (20,000 episodes) or smoke (a few hundred)."),
          jobs: int = typer.Option(2, min=1, help="Runs trained in parallel (one core each): an integer >= 1."),
          executor: str = typer.Option("local", help="local (process pool) or ray."),
          dry_run: bool = typer.Option(False, "--dry-run", help="List the runs and their status only."),
          data_dir: Path = typer.Option(None, help="Run cache (default: $REPRO_DATA_DIR or the checkout's data/ "
                                                   "for full, the checkout's runs/<budget>/ otherwise)."),
          algo: str = typer.Option(None, help="Only these algorithms' runs: a comma list of "
                                              f"{', '.join(algorithms.ALGORITHMS)}.")):
    """Train and test every missing run of an artifact, parents first; complete runs are skipped (exit 1 if a
    run failed)."""
    from repro.experiments import sweep as sweeps

    ids = "all" if artifact == "all" else [a.strip() for a in artifact.split(",") if a.strip()]
    data_dir = _out_path(data_dir, "--data-dir", is_dir=True)
    algos = None if algo is None else _csv(algo, str)
    with _on_interrupt(lambda: _sweep_saved(ids, budget, data_dir, algos)):
        result = sweeps.sweep(ids, budget=budget, jobs=jobs, executor=executor, dry_run=dry_run, data_dir=data_dir,
                              algos=algos)
    if not result.ok:
        raise typer.Exit(1)


def _sweep_saved(ids, budget: str, data_dir: Path | None, algos) -> str:
    from repro.experiments import sweep as sweeps
    from repro.runs import RunStatus

    planned, _ = sweeps.plan(ids, budget, data_dir, algos=algos)
    done = sum(p.status is RunStatus.COMPLETE for p in planned)
    where = data_dir if data_dir is not None else sweeps.default_data_dir(budget)
    return (f"{done} of {len(planned)} runs complete in {where} (INDEX.csv rewritten); the same command resumes "
            "the others from their last checkpoints")


@app.command()
def figure(n: str = typer.Argument(..., help=f"Figure: {_artifacts('figure')} (or its number: 9 = fig9), or "
                                              "'list' (every artifact and its cache status)."),
           budget: str = typer.Option("full", help="full or smoke."),
           out: Path = typer.Option(None, help="Output directory (default: the checkout's paper_figures/; smoke: "
                                               "runs/smoke/paper_figures/)."),
           allow_partial: bool = typer.Option(False, "--allow-partial", help="Draw what is cached."),
           data_dir: Path = typer.Option(None, help=DATA_DIR_HELP)):
    """Draw a figure of the paper's Section V from cached runs (paper_figures/figNN.png/.pdf/.csv)."""
    from repro import figures

    if n == "list":
        figures.print_figure_list(budget=budget, data_dir=data_dir)
        return
    written = figures.figure(_number(n), budget=budget, out=_out_path(out, "--out", is_dir=True),
                             allow_partial=allow_partial, data_dir=data_dir)
    for p in written:
        _out(str(p))


@app.command()
def table(n: str = typer.Argument(..., help=f"Table: {_artifacts('table')} (or its number: 1 = table1)."),
          budget: str = typer.Option("full", help="full or smoke."),
          out: Path = typer.Option(None, help="Output directory (default: the checkout's paper_figures/; smoke: "
                                              "runs/smoke/paper_figures/)."),
          allow_partial: bool = typer.Option(False, "--allow-partial", help="Fill what is cached."),
          data_dir: Path = typer.Option(None, help=DATA_DIR_HELP)):
    """Build a table of the paper from cached runs (paper_figures/tableN.md/.csv/.tex)."""
    from repro import figures

    written = figures.table(_number(n), budget=budget, out=_out_path(out, "--out", is_dir=True),
                            allow_partial=allow_partial, data_dir=data_dir)
    for p in written:
        _out(str(p))


@app.command()
def leaderboard(mode: str = typer.Option("hard", help="Traffic density: easy, medium or hard."),
                test_set: str = typer.Option("paper", "--test-set", help="paper (the 30 test episodes every "
                                             "repro eval plays) or power (the high-power set, DECISIONS.md §2)."),
                out: Path = typer.Option(None, help="Also write the leaderboard as CSV to this file."),
                data_dir: Path = typer.Option(None, help=DATA_DIR_HELP)):
    """Every algorithm with complete cached runs of a density, one row each, beside bs + T_n = 8: collision rate,
    speed and return with 95 % CIs, IQM test return and P(improvement) (repro/experiments/leaderboard.py). A
    plugin's runs appear as soon as they are tested."""
    from rich.console import Console

    from repro import paths as repro_paths
    from repro.errors import ReproUsageError
    from repro.experiments import leaderboard as board
    from repro.experiments import registry
    from repro.figures import leaderboard as view
    from repro.scenario import MODES

    if mode not in MODES:
        raise ReproUsageError(f"Invalid value for '--mode': {mode!r}; choose one of {', '.join(MODES)}")
    if test_set not in board.TEST_SETS:
        raise ReproUsageError(f"Invalid value for '--test-set': {test_set!r}; choose one of "
                              f"{', '.join(board.TEST_SETS)}")
    out = _out_path(out, "--out", is_dir=False)
    df = board.leaderboard_frame(repro_paths.cached_data_dir(data_dir), mode, test_set=test_set)
    Console().print(view.rich_table(registry.get("leaderboard", "table"), df))
    if out is not None:
        from repro.runs import atomic_write_text

        atomic_write_text(out, df.to_csv(index=False, lineterminator="\n"))
        _out(str(out))


@export_app.command("marl-eval")
def export_marl_eval(out: Path = typer.Argument(..., help="JSON file to write (marl-eval's raw-data layout)."),
                     artifact: str = typer.Option(None, help="Only this artifact's runs (default: every cached run)."),
                     data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
                     progress: bool = typer.Option(True, help="Show a progress bar.")):
    """Every complete cached run (or an artifact's) as marl-eval's JSON: environment -> task (density) ->
    algorithm -> run (seed) -> in-training evaluations by environment step, and the final test as absolute
    metrics (repro/experiments/export.py)."""
    from repro.experiments.export import export_marl_eval as export

    path, n = export(_out_path(out, "OUT", is_dir=False), paths.data_dir(data_dir), artifact, progress)
    _out(f"{path}: {n} runs")


@app.command()
def compare(data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
            out: Path = typer.Option(None, help="Scorecard to write (default: the checkout's docs/reproduction.md); "
                                                "the claims ledger claims.csv goes beside it (default: the "
                                                "checkout's paper_figures/).")):
    """Write the scorecard and the claims ledger: every number of the paper beside ours and every claim scored
    (DECISIONS.md §7)."""
    from repro.experiments.compare import compare as write_compare

    out = _out_path(out, "--out", is_dir=False)
    claims_out = out.parent if out is not None else paths.local("paper_figures")
    _out(str(write_compare(data_dir, out=out, claims_out=claims_out)))


@app.command()
def check(run: list[str] = typer.Argument(None, help="With --rerun: re-test only these runs (run ids or run "
                                                     "directories; default every cached run)."),
          artifact: str = typer.Option(None, "--artifact", help=f"With --rerun: re-test only the cached runs of "
                                                                 f"this artifact ({_artifacts()})."),
          data_dir: Path = typer.Option(None, help=DATA_DIR_HELP),
          bounds: Path = typer.Option(None, help="Tolerance bands (default: tolerances.toml of the data directory)."),
          suggest: str = typer.Option(None, help=f"Print bands around the cached cells of this table "
                                                 f"({_artifacts('table')}) as TOML to append to the bounds file."),
          write: bool = typer.Option(False, help="With --suggest: replace that table's bands in the bounds file."),
          rerun: bool = typer.Option(False, "--rerun", help="First re-test every cached model with the current code "
                                                            "(a shadow cache; the cache is not touched): every "
                                                            "test.csv must equal the cached one (timings aside) and "
                                                            "the bands judge the fresh numbers. Heavy: the MPC's "
                                                            "runs take most of an hour."),
          jobs: int = typer.Option(1, min=1, help="With --rerun: runs re-tested in parallel (one core each): an "
                                                  "integer >= 1.")):
    """Check every headline number of the cache against its band in tolerances.toml (exit 1 if one leaves its
    band or, with --rerun, if a re-test differs from the cache)."""
    from repro.experiments import tolerances

    data_dir = paths.cached_data_dir(data_dir)
    bounds = bounds if bounds is not None else tolerances.default_path(data_dir)
    if suggest is not None:
        if write:
            _out(f"{len(tolerances.rewrite(suggest, data_dir, bounds))} bands for {suggest} in {bounds}")
        else:
            console.print(tolerances.to_toml(tolerances.suggest(suggest, data_dir)), end="", highlight=False,
                          markup=False, soft_wrap=True)
        return
    if (run or artifact) and not rerun:
        raise InputError("runs to re-test and --artifact need --rerun")
    only = _rerun_selection(data_dir, run, artifact) if (run or artifact) else None
    loaded = tolerances.load(bounds)
    if not rerun:
        failed = _report_bands(tolerances.check(data_dir, bounds=loaded), len(loaded))
    else:
        import tempfile

        from repro.experiments import retest

        with tempfile.TemporaryDirectory(prefix="repro-rerun-") as shadow, \
                _on_interrupt(lambda: f"nothing written (the re-tests ran in a temporary directory; {data_dir} is "
                                      "untouched)"):
            results = retest.retest_cache(data_dir, shadow, jobs=jobs, only=only)
            differ = [r for r in results if not r.equal]
            for r in differ:
                _out(f"differs: {r}", err)
            _out(f"re-tested {len(results)} runs with the current code: {len(results) - len(differ)} equal to the "
                 f"cache, {len(differ)} differ")
            failed = _report_bands(tolerances.check(shadow, bounds=loaded), len(loaded)) or bool(differ)
    if failed:
        raise typer.Exit(1)


def _rerun_selection(data_dir: Path, names, artifact: str | None) -> list[Path]:
    """The run directories ``check --rerun RUN... --artifact NAME`` re-tests (both given: the union)."""
    from repro.experiments import cache, registry

    dirs = cache.run_dirs(data_dir, names) if names else []
    if artifact is not None:
        ids = [s.run_id for s in registry.get(artifact).specs()]
        found = [data_dir / "runs" / i for i in ids if (data_dir / "runs" / i / "test.csv").is_file()]
        if not found:
            raise InputError(f"--artifact {artifact}: none of its {len(ids)} runs is tested in {data_dir}")
        dirs += found
    return dirs


def _report_bands(violations, n_bounds: int) -> bool:
    for v in violations:
        _out(f"outside: {v}", err)
    _out(f"{n_bounds - len(violations)} bounds hold, {len(violations)} violated")
    return bool(violations)


@app.command()
def rollout(backend: str = typer.Option("highway", help="fast or highway."),
            mode: str = typer.Option("hard", help="easy, medium or hard."),
            seed: int = typer.Option(0, help="Episode seed."),
            policy: str = typer.Option("idle", help="idle, random (uniform over valid actions), or a run directory "
                                                    "(e.g. data/runs/<run>): its trained policy, sampled."),
            lanes: int = typer.Option(None, help="Through lanes: 1 (the paper's main scenario) or 2 (§V-G); "
                                                 "default 1, or the policy run's."),
            tn: str = _horizon_option(None, f"Safety supervisor horizon T_n: {TN_RANGE}, or 'none' (off); default "
                                            "off, or the policy run's own."),
            out: Path = typer.Option(None, help="CSV of per-step vehicle states and rewards (default rollout.csv "
                                                "when no --video is asked for)."),
            video: Path = typer.Option(None, "--video", help="Video of the episode, one frame per 1/15 s sub-step "
                                                             "(.gif, or .mp4 with imageio-ffmpeg); supervisor "
                                                             "replacements in orange.")):
    """Run one episode and write every vehicle's state and reward per step (debugging, parity work) and/or
    a video of it."""
    from repro.envs import make_env
    from repro.sim.rollout import rollout as run_rollout

    if video is not None and video.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--video must name a .gif or .mp4 file, got {video.name!r}")
    make_act, task, title = _rollout_policy(policy, mode, backend, seed, lanes, tn)
    if out is None and video is None:
        out = Path("rollout.csv")
    out, video = _out_path(out, "--out", is_dir=False), _out_path(video, "--video", is_dir=False)
    if out is not None:
        console.print(str(run_rollout(make_env(task), seed, make_act(), out)))
    if video is not None:
        from rich.progress import Progress

        from repro.sim.video import episode_video

        env = make_env(task)
        with Progress(transient=True) as bar:
            task = bar.add_task(f"rendering {video.name}", total=None)
            path, subs = episode_video(env, make_act(), video, seed=seed, title=f"{mode}, seed {seed}, {title}",
                                       on_frame=lambda: bar.update(task, advance=1, total=env.steps * SUBSTEPS))
        replaced = sum(int(s.replaced.sum()) for s in subs if s.substep == 1)
        console.print(f"{path} ({len(subs)} frames, one per sub-step; {env.steps} policy steps, "
                      f"{replaced} supervisor replacements)")


def _rollout_policy(policy: str, mode: str, backend: str, seed: int, lanes: int | None, horizon):
    """(fresh-actor factory, task, label) of ``repro rollout --policy``: the policy run's own task in traffic
    ``mode`` on ``backend``, with the horizon asked for."""
    from repro.sim.rollout import POLICIES, actor
    from repro.task import Task

    if policy in POLICIES:  # a fresh actor each time: the CSV and the video play the same episode
        task = Task(mode=mode, backend=backend, lanes=1 if lanes is None else lanes,
                    tn=None if horizon == "run" else horizon)
        return (lambda: actor(policy, seed)), task, f"{policy} policy"
    if not Path(policy).is_dir():
        raise InputError(f"unknown policy {policy!r}; choose idle, random or a run directory")
    from repro.experiments.replay import load_run, rollout_actor

    run = load_run(policy)
    if lanes is not None and lanes != run.lanes:
        raise InputError(f"--lanes {lanes}: the policy of {run.path.name} acts on {run.lanes} through lane(s)")
    task = run.task.replace(mode=mode, backend=backend, **({} if horizon == "run" else {"tn": horizon}))
    return (lambda: rollout_actor(run, seed)), task, f"policy {run.path.name}"


@cache_app.command("verify")
def cache_verify(run: list[str] = typer.Argument(None, help="Run ids or run directories (default: every run of "
                                                           "the cache)."),
                 data_dir: Path = typer.Option(None, help=DATA_DIR_HELP)):
    """Check cached runs against their manifests: every file the run contract declares (columns, row counts,
    values), test.json, model.pt (it loads; its SHA-256 when the manifest records model_sha256); a table of
    the damaged files, exit 1 if there is one."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from rich.table import Table

    from repro.experiments import cache

    dirs = cache.run_dirs(paths.cached_data_dir(data_dir), run)
    with Progress(TextColumn("verify"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err,
                  transient=True) as bar:
        task = bar.add_task("runs", total=len(dirs))
        damaged = cache.verify(dirs, on_run=lambda: bar.advance(task))
    if damaged:
        t = Table(title=f"{len(damaged)} of {len(dirs)} runs damaged")
        for column in ("run", "file", "problem", "fix"):
            t.add_column(column, overflow="fold")
        for name, errors in damaged.items():
            for e in errors:
                t.add_row(name, e.path.name, getattr(e, "problem", str(e)), getattr(e, "fix", ""))
        console.print(t, highlight=False, markup=False)
        raise typer.Exit(1)
    _out(f"{len(dirs)} runs verified: no damaged file")


def _size(size: int) -> str:
    """Bytes as MB, or kB below one MB."""
    return f"{size / 1e6:.2f} MB" if size >= 1e6 else f"{size / 1e3:.1f} kB"


@cache_app.command("orphans")
def cache_orphans(delete: bool = typer.Option(False, "--delete", help="Delete them (asks nothing; a run a live "
                                                                      "process is training in is kept)."),
                  data_dir: Path = typer.Option(None, help=DATA_DIR_HELP)):
    """List the run directories no artifact declares (the registry's grids, curriculum parents included), with
    the bytes of their files, largest first; nothing is deleted without --delete."""
    from repro.experiments import cache, registry

    root = paths.cached_data_dir(data_dir)
    found = cache.orphans(root, (s.run_id for s in registry.declared_runs()))
    if not delete:
        for o in found:
            busy = "" if o.training_pid is None else f"  (pid {o.training_pid} is training in it)"
            _out(f"{_size(o.size):>9}  {o.path.name}{busy}")
        total = sum(o.size for o in found)
        _out(f"{len(found)} run directories of {root / 'runs'} declared by no artifact, {_size(total)}"
             + (": `repro cache orphans --delete` deletes them" if found else ""))
        return
    deleted = cache.delete_orphans(root, found)
    for o in deleted:
        _out(f"deleted {o.path} ({_size(o.size)})")
    for o in found:
        if o not in deleted:
            _out(f"kept {o.path}: pid {o.training_pid} is training in it")
    _out(f"{len(deleted)} run directories deleted, {_size(sum(o.size for o in deleted))}")


@bench_app.command("sim")
def bench_sim(mode: str = typer.Option("hard", help="easy, medium or hard."),
              episodes: int = typer.Option(3, min=1, help="Seeded episodes for the highway backend."),
              as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Policy steps/s of both backends on the same seeded episodes, their ratio, resets/s, compile time."""
    from repro.sim.bench import bench_sim as run
    from repro.sim.bench import print_sim

    result = run(mode, episodes)
    _print_json(result) if as_json else print_sim(result, console)


@bench_app.command("supervisor")
def bench_supervisor(modes: str = typer.Option("easy,medium,hard", help="Comma-separated modes."),
                     tns: str = typer.Option(",".join(map(str, T_N)), callback=lambda v: _horizons(v, False),
                                             help=f"Comma-separated horizons T_n, each {TN_RANGE}."),
                     states: int = typer.Option(1000, min=1, help="States per (mode, T_n) for the timing."),
                     episodes: int = typer.Option(100, min=1, help="Episodes per collision-rate cell."),
                     as_json: bool = typer.Option(False, "--json", help="Print JSON lists.")):
    """Supervisor decision time (mean, p99) per mode x T_n, and the collision rate it leaves to a random
    masked policy (off, T_n = 3, T_n = 8)."""
    from repro.safety.bench import bench_supervisor as run
    from repro.safety.bench import print_supervisor

    result = run(_csv(modes, str), tns, states, episodes)
    _print_json(result) if as_json else print_supervisor(result, console)


@bench_app.command("train")
def bench_train(modes: str = typer.Option("easy,medium,hard", help="Comma-separated modes."),
                tns: str = typer.Option("none,8", callback=lambda v: _horizons(v),
                                        help=f"Comma-separated T_n, each {TN_RANGE} or 'none' (no supervisor)."),
                episodes: int = typer.Option(500, help="Training episodes per cell."),
                algo: str = typer.Option(algorithms.TRAINED_HERE[0],
                                         help=f"One of {', '.join(algorithms.TRAINED_HERE)} (use --tns none for one "
                                              "the supervisor does not apply to)."),
                as_json: bool = typer.Option(False, "--json", help="Print a JSON list.")):
    """Training episodes/s for bs and bs + T_n (or a benchmark), with the projected wall time of a
    20,000-episode run."""
    from repro.algos.bench import bench_train as run
    from repro.algos.bench import print_train

    result = run(_csv(modes, str), tns, episodes, algo=algo)
    _print_json(result) if as_json else print_train(result, console)


@bench_app.command("decision")
def bench_decision(artifact: str = typer.Argument("table2", help="Artifact whose supervised runs to time."),
                   data_dir: Path = typer.Option(Path("data"), help="Run cache."),
                   episodes: int = typer.Option(6, help="Test episodes replayed per run (the first warms up)."),
                   force: bool = typer.Option(False, "--force", help="Measure runs already measured again."),
                   as_json: bool = typer.Option(False, "--json", help="Print a JSON list.")):
    """Table II's decision time: replay cached test episodes of each supervised run, time every supervisor call
    and the simulator step around it; record the medians and their ratio in the run's timing.json."""
    from repro.experiments import decision_time

    if episodes < 2:
        raise InputError(f"--episodes must be >= 2 (one warm-up episode), got {episodes}")
    from repro.experiments import registry

    registry.get(artifact)  # unknown artifact: a one-line error
    result = decision_time.measure(decision_time.artifact_runs(artifact, data_dir), episodes, force=force,
                                   progress=not as_json)
    if as_json:
        _print_json(result)
        return
    for r in result:
        console.print(f"{r['run_id']}: {r['supervisor_ms_median']:.3f} ms per decision, "
                      f"{r['sim_step_ms_median']:.3f} ms per simulator step (ratio {r['ratio']:.2f})")
    console.print(f"{len(result)} runs measured")


def _number(n: str) -> int | str:
    """A paper number (``9``) or an artifact id (``figS1``, ``tableS1``)."""
    return int(n) if n.strip().isdigit() else n.strip()


def _csv(text: str, kind):
    try:
        return [kind(t.strip()) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"cannot parse {text!r} as a comma-separated list") from None


def _out_path(path: Path | None, option: str, is_dir: bool) -> Path | None:
    """An output path given on the command line: a directory (``is_dir``) or a file, in a directory that
    exists (no parent directory is invented)."""
    if path is None or (is_dir and path.is_dir()):
        return path
    if path.exists() and path.is_dir() != is_dir:
        raise InputError(f"{option} {path} is a " + ("file, not a directory" if is_dir else "directory; give a file"))
    if not path.parent.is_dir():
        raise InputError(f"{option} {path}: directory {path.parent} does not exist")
    return path


def main(argv: list[str] | None = None) -> int:
    """Console entry point: the exit codes of the module docstring, every error on one line."""
    from repro.errors import USER_ERRORS, first_line

    try:
        code = app(args=argv, standalone_mode=False)  # without standalone mode typer returns the exit code
    except Interrupted as e:
        _out(f"interrupted: {e}", err)
        return 130
    except typer.Abort as e:
        if isinstance(e.__cause__, EOFError):  # click's word for any EOFError: a file that ended early, no Ctrl-C
            _out(f"error: a file ended early ({first_line(e.__cause__)}); repro cache verify names damaged runs", err)
            return 2
        _out("aborted", err)  # end of input at a prompt
        return 130
    except UsageError as e:
        if type(e).__name__ == "NoArgsIsHelpError" and e.ctx is not None:  # bare `repro`: show the help
            console.print(e.ctx.get_help(), highlight=False, markup=False)
            return 0
        _out(f"error: {first_line(e.format_message() or e)}", err)
        return 2
    except (InputError, *USER_ERRORS) as e:
        _out(f"error: {first_line(e, 400)}", err)
        return 2
    except OSError as e:  # a path the command cannot create or open (read-only, no permission, no space)
        if e.filename is None or not USER_ERRORS:
            raise
        _out(f"error: {e.filename}: {e.strerror or first_line(e)}", err)
        return 2
    if code == 130:  # typer turned a Ctrl-C outside the commands' own handlers into exit code 130
        _out(f"interrupted: {NOTHING_HALF_WRITTEN}", err)
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
