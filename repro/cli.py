"""``repro``: train, evaluate, sweep, draw the paper's figures and tables, benchmark.

Every command reads its options from config dataclasses or plain arguments and calls into the package;
heavy imports (torch, numba kernels) happen inside the commands so ``repro figure`` stays fast.
Bad input ends with a one-line ``error: ...`` and exit code 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer
from rich.console import Console

from repro.algos.config import CONFIGS
from repro.config import union_options

try:  # typer >= 0.24 vendors click
    from typer._click.exceptions import UsageError
except ImportError:  # pragma: no cover
    from click import UsageError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Reproduction suite for Chen et al. (IEEE T-ITS 2023): MARL on-ramp merging.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks: simulator, supervisor, training speed.")
app.add_typer(bench_app, name="bench")
console = Console()
err = Console(stderr=True)


class InputError(Exception):
    """Bad user input: reported on one line, exit code 2."""


def _print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=None) + "\n")


# help of a train option whose meaning differs between the algorithms' configs
TRAIN_HELP = {"lr": "Learning rate: RMSprop's (ma2c, maa2c; mappo's actor) or K-FAC's (maacktr)."}


@app.command()
@union_options(CONFIGS, aliases={"w_c": ["--wc", "--w-c"], "tn": ["--tn"]}, helps=TRAIN_HELP,
               key_help="Learning algorithm: ma2c (the paper's baseline) or one of the paper's MARL benchmarks "
                        "maa2c, mappo, maacktr (global reward, no masking, no supervisor).")
def train(cfg, run_dir: Path = typer.Option(None, "--run-dir", help="Run directory (default: runs/<run id>).")):
    """Train MA2C (the paper's baseline, optionally with the safety supervisor) or a MARL benchmark (MAA2C,
    MAPPO, MAACKTR); resumes an interrupted run."""
    from repro.algos.evaluate import algo_module
    from repro.algos.runs import run_id

    run_dir = run_dir or Path("runs") / run_id(cfg)
    out = algo_module(cfg.algo).train(cfg, run_dir, progress=True)
    console.print(f"trained: {out}")


@app.command("eval")
def eval_(run: Path = typer.Argument(..., help="Run directory of a trained run."),
          progress: bool = typer.Option(True, help="Show a progress bar."),
          tn: str = typer.Option(None, "--tn", help="Test under this supervisor horizon instead of the run's own "
                                                    "('none' = off); prints the summary, writes nothing.")):
    """Final test of a trained run: 30 episodes (seeds 0..580 step 20); writes test.csv and test.json."""
    from repro.algos import evaluate, runs

    if runs.read_manifest(run) is None:
        raise InputError(f"{run} is not a run directory (no manifest.json)")
    if tn is not None:
        from repro.experiments.swap_test import swap_test

        horizon = None if tn.strip().lower() == "none" else int(tn) if tn.strip().isdigit() else 0
        if horizon is not None and horizon < 1:
            raise InputError(f"--tn takes a horizon >= 1 or 'none', got {tn!r}")
        summary = swap_test(run, horizon)
    else:
        summary = evaluate.test_run(run, progress=progress)
    _print_json(summary)


@app.command()
def sweep(artifact: str = typer.Argument(..., help="Artifact id (fig8, table1, ...), a comma list, or all."),
          budget: str = typer.Option("full", help="full (20,000 episodes) or smoke (a few hundred)."),
          jobs: int = typer.Option(2, help="Runs trained in parallel (one core each)."),
          executor: str = typer.Option("local", help="local (process pool) or ray."),
          dry_run: bool = typer.Option(False, "--dry-run", help="List the runs and their status only."),
          data_dir: Path = typer.Option(None, help="Run cache (default: data/ for full, runs/smoke/ for smoke)."),
          algo: str = typer.Option(None, help="Only these algorithms' runs (comma list, e.g. mpc or maa2c,mappo).")):
    """Train and test every missing run of an artifact, parents first; complete runs are skipped."""
    from repro.experiments.sweep import sweep as run_sweep

    ids = "all" if artifact == "all" else [a.strip() for a in artifact.split(",") if a.strip()]
    result = run_sweep(ids, budget=budget, jobs=jobs, executor=executor, dry_run=dry_run, data_dir=data_dir,
                       algos=None if algo is None else _csv(algo, str))
    if not result.ok:
        raise typer.Exit(1)


@app.command()
def figure(n: str = typer.Argument(..., help="Figure number of the paper (or an id such as figS1), or 'list'."),
           budget: str = typer.Option("full", help="full or smoke."),
           out: Path = typer.Option(None, help="Output directory (default: paper_figures/, smoke: runs/smoke/)."),
           allow_partial: bool = typer.Option(False, "--allow-partial", help="Draw what is cached."),
           data_dir: Path = typer.Option(None, help="Run cache (default by budget).")):
    """Draw a figure of the paper's Section V from cached runs (paper_figures/figNN.png/.pdf/.csv)."""
    from repro import figures

    if n == "list":
        figures.print_figure_list(budget=budget, data_dir=data_dir)
        return
    paths = figures.figure(_number(n), budget=budget, out=out, allow_partial=allow_partial, data_dir=data_dir)
    for p in paths:
        console.print(str(p))


@app.command()
def table(n: str = typer.Argument(..., help="Table number of the paper (1, 2, 3) or an id such as tableS1."),
          budget: str = typer.Option("full", help="full or smoke."),
          out: Path = typer.Option(None, help="Output directory (default: paper_figures/, smoke: runs/smoke/)."),
          allow_partial: bool = typer.Option(False, "--allow-partial", help="Fill what is cached."),
          data_dir: Path = typer.Option(None, help="Run cache (default by budget).")):
    """Build a table of the paper from cached runs (paper_figures/tableN.md/.csv/.tex)."""
    from repro import figures

    paths = figures.table(_number(n), budget=budget, out=out, allow_partial=allow_partial, data_dir=data_dir)
    for p in paths:
        console.print(str(p))


@app.command()
def compare(data_dir: Path = typer.Option(Path("data"), help="Run cache."),
            out: Path = typer.Option(Path("docs/reproduction.md"), help="Scorecard to write.")):
    """Write the scorecard: every number of the paper beside ours, flagged outside the paper's noise."""
    from repro.experiments.compare import compare as write_compare

    console.print(str(write_compare(data_dir, out=out)))


@app.command()
def check(data_dir: Path = typer.Option(Path("data"), help="Run cache."),
          bounds: Path = typer.Option(Path("data/tolerances.toml"), help="Tolerance bands."),
          suggest: str = typer.Option(None, help="Print bands around the cached cells of this table "
                                                 "(e.g. table2) as TOML to append to the bounds file."),
          write: bool = typer.Option(False, help="With --suggest: replace that table's bands in the bounds file.")):
    """Check every headline number of the cache against its band in data/tolerances.toml (exit 1 if any leaves)."""
    from repro.experiments import tolerances

    if suggest is not None:
        if write:
            console.print(f"{len(tolerances.rewrite(suggest, data_dir, bounds))} bands for {suggest} in {bounds}")
        else:
            console.print(tolerances.to_toml(tolerances.suggest(suggest, data_dir)), end="", highlight=False,
                          markup=False, soft_wrap=True)
        return
    violations = tolerances.check(data_dir, path=bounds)
    for v in violations:
        err.print(f"outside: {v}", highlight=False, markup=False, soft_wrap=True)
    console.print(f"{len(tolerances.load(bounds)) - len(violations)} bounds hold, {len(violations)} violated")
    if violations:
        raise typer.Exit(1)


@app.command()
def rollout(backend: str = typer.Option("highway", help="fast or highway."),
            mode: str = typer.Option("hard", help="easy, medium or hard."),
            seed: int = typer.Option(0, help="Episode seed."),
            policy: str = typer.Option("idle", help="idle, random (uniform over valid actions), or a run directory "
                                                    "(e.g. data/runs/<run>): its trained policy, sampled."),
            lanes: int = typer.Option(None, help="Through lanes: 1 (the paper's main scenario) or 2 (§V-G); "
                                                 "default 1, or the policy run's."),
            tn: str = typer.Option(None, "--tn", help="Safety supervisor horizon T_n ('none' = off); default off, "
                                                      "or the policy run's own."),
            out: Path = typer.Option(None, help="CSV of per-step vehicle states and rewards (default rollout.csv "
                                                "when no --video is asked for)."),
            video: Path = typer.Option(None, "--video", help="Video of the episode, one frame per 1/15 s sub-step "
                                                             "(.gif, or .mp4 with imageio-ffmpeg); supervisor "
                                                             "replacements in orange.")):
    """Run one episode and write every vehicle's state and reward per step (debugging, parity work) and/or
    a video of it."""
    from repro.sim.rollout import rollout as run_rollout

    horizon = "run"
    if tn is not None:
        horizon = None if tn.strip().lower() == "none" else int(tn) if tn.strip().isdigit() else 0
        if horizon is not None and horizon < 1:
            raise InputError(f"--tn takes a horizon >= 1 or 'none', got {tn!r}")
    if video is not None and video.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--video must name a .gif or .mp4 file, got {video.name!r}")
    make_act, config, title = _rollout_policy(policy, seed, lanes, horizon)
    if out is None and video is None:
        out = Path("rollout.csv")
    if out is not None:
        console.print(str(run_rollout(backend, mode, seed, make_act(), out, **config)))
    if video is not None:
        from rich.progress import Progress

        from repro.sim import make_env
        from repro.sim.video import episode_video

        env = make_env(mode, backend=backend, **config)
        with Progress(transient=True) as bar:
            task = bar.add_task(f"rendering {video.name}", total=None)
            path, subs = episode_video(env, make_act(), video, seed=seed, title=f"{mode}, seed {seed}, {title}",
                                       on_frame=lambda: bar.update(task, advance=1, total=env.steps * 3))
        replaced = sum(int(s.replaced.sum()) for s in subs if s.substep == 1)
        console.print(f"{path} ({len(subs)} frames, one per sub-step; {env.steps} policy steps, "
                      f"{replaced} supervisor replacements)")


def _rollout_policy(policy: str, seed: int, lanes: int | None, horizon):
    """(fresh-actor factory, make_env config, label) of ``repro rollout --policy``."""
    if policy in ("idle", "random"):
        config = {"lanes": 1 if lanes is None else lanes, "supervisor": None if horizon == "run" else horizon}
        return (lambda: policy), config, f"{policy} policy"
    if not Path(policy).is_dir():
        raise InputError(f"unknown policy {policy!r}; choose idle, random or a run directory")
    from repro.experiments.replay import load_run, rollout_actor

    run = load_run(policy)
    if lanes is not None and lanes != run.lanes:
        raise InputError(f"--lanes {lanes}: the policy of {run.path.name} acts on {run.lanes} through lane(s)")
    c = run.cfg
    config = {"lanes": run.lanes, "reward": c.reward, "w_c": c.w_c, "w_l": getattr(c, "w_l", None),
              "supervisor": c.tn if horizon == "run" else horizon}
    return (lambda: rollout_actor(run, seed)), config, f"policy {run.path.name}"


@bench_app.command("sim")
def bench_sim(mode: str = typer.Option("hard", help="easy, medium or hard."),
              episodes: int = typer.Option(3, help="Seeded episodes for the highway backend."),
              as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")):
    """Policy steps/s of both backends on the same seeded episodes, their ratio, resets/s, compile time."""
    from repro.sim.bench import bench_sim as run
    from repro.sim.bench import print_sim

    result = run(mode, episodes)
    _print_json(result) if as_json else print_sim(result, console)


@bench_app.command("supervisor")
def bench_supervisor(modes: str = typer.Option("easy,medium,hard", help="Comma-separated modes."),
                     tns: str = typer.Option("3,6,7,8,9,10,12,14", help="Comma-separated horizons T_n."),
                     states: int = typer.Option(1000, help="States per (mode, T_n) for the timing."),
                     episodes: int = typer.Option(100, help="Episodes per collision-rate cell."),
                     as_json: bool = typer.Option(False, "--json", help="Print JSON lists.")):
    """Supervisor decision time (mean, p99) per mode x T_n, and the collision rate it leaves to a random
    masked policy (off, T_n = 3, T_n = 8)."""
    from repro.safety.bench import bench_supervisor as run
    from repro.safety.bench import print_supervisor

    result = run(_csv(modes, str), _csv(tns, int), states, episodes)
    _print_json(result) if as_json else print_supervisor(result, console)


@bench_app.command("train")
def bench_train(modes: str = typer.Option("easy,medium,hard", help="Comma-separated modes."),
                tns: str = typer.Option("none,8", help="Comma-separated T_n ('none' = no supervisor)."),
                episodes: int = typer.Option(500, help="Training episodes per cell."),
                algo: str = typer.Option("ma2c", help="ma2c, or a benchmark: maa2c, mappo, maacktr (use --tns none)."),
                as_json: bool = typer.Option(False, "--json", help="Print a JSON list.")):
    """Training episodes/s for bs and bs + T_n (or a benchmark), with the projected wall time of a
    20,000-episode run."""
    from repro.algos.bench import bench_train as run
    from repro.algos.bench import print_train

    tn_list = [None if t.lower() == "none" else _csv(t, int)[0] for t in _csv(tns, str)]
    result = run(_csv(modes, str), tn_list, episodes, algo=algo)
    _print_json(result) if as_json else print_train(result, console)


def _number(n: str) -> int | str:
    """A paper number (``9``) or an artifact id (``figS1``, ``tableS1``)."""
    return int(n) if n.strip().isdigit() else n.strip()


def _csv(text: str, kind):
    try:
        return [kind(t.strip()) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"cannot parse {text!r} as a comma-separated list") from None


def main(argv: list[str] | None = None) -> int:
    """Console entry point: one-line errors with exit code 2 for bad input."""
    from repro.errors import USER_ERRORS

    try:
        app(args=argv, standalone_mode=False)
    except typer.Exit as e:
        return e.exit_code
    except typer.Abort:
        err.print("aborted")
        return 130
    except UsageError as e:
        if type(e).__name__ == "NoArgsIsHelpError" and e.ctx is not None:  # bare `repro`: show the help
            console.print(e.ctx.get_help(), highlight=False, markup=False)
            return 0
        msg = e.format_message().splitlines()[0] if e.format_message() else str(e)
        err.print(f"error: {msg}", highlight=False, markup=False, soft_wrap=True)
        return 2
    except (InputError, *USER_ERRORS) as e:
        err.print(f"error: {str(e).splitlines()[0] if str(e) else type(e).__name__}", highlight=False, markup=False,
                  soft_wrap=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
