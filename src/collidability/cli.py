"""The ``collidability`` command: run, compare, sweep, latency, fit-ellipsoids, robots, view."""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path

import typer

from .errors import CollidabilityError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Obstacle avoidance for redundant arms with the collidability measure (Choi & Kim).")

class MeasureChoice(str, Enum):
    collidability = "collidability"
    min_distance = "min_distance"
    none = "none"


class FitMethod(str, Enum):
    mvee = "mvee"
    spheroid = "spheroid"


class ExecutorChoice(str, Enum):
    local = "local"
    dask = "dask"


class FamilyChoice(str, Enum):  # scene_families.FAMILIES (tests/test_families.py holds them equal)
    collision_course = "collision_course"
    near_miss = "near_miss"
    crossing = "crossing"
    static_clutter = "static_clutter"
    hand = "hand"
    table_clutter = "table_clutter"
    shelf = "shelf"
    moving_shapes = "moving_shapes"


class EngineChoice(str, Enum):
    pinocchio = "pinocchio"
    mujoco = "mujoco"


MeasureOpt = typer.Option(None, "--measure", help="the avoidance measure (overrides the config)")
DurationOpt = typer.Option(None, "--duration", help="simulated time in seconds (overrides the config)")
QuietOpt = typer.Option(False, "--quiet", "-q", help="no progress bars")
EngineOpt = typer.Option(None, "--engine", help="the physics engine (overrides simulation.engine); mujoco needs "
                         "pip install 'collidability[mujoco]'")
LookaheadOpt = typer.Option(None, "--lookahead/--no-lookahead",
                            help="switch the safety filter's look-ahead (controller.safety.lookahead) on or off; "
                                 "it needs the filter (default: as the config says)")
SafetyOpt = typer.Option(None, "--safety/--no-safety",
                         help="switch the safety filter (controller.safety) on or off (default: as the config says)")


def _fail(exc: Exception) -> None:
    typer.secho(f"error: {exc}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


def _with_engine(config, engine: EngineChoice | None):
    """``config`` with ``simulation.engine`` set to ``engine`` (unchanged for ``None``)."""
    if engine is None:
        return config
    config = config.model_copy(deep=True)
    config.simulation.engine = engine.value
    return config


def _out_dir(config, out: Path | None, suffix: str = "") -> Path:
    """``--out``, else ``<outputs.dir>/<name><suffix>`` (relative to the working directory; the name
    made one safe folder name)."""
    from .experiment.run import output_folder

    return out if out is not None else output_folder(config, suffix)


def _summary(metrics: dict) -> str:
    keys = ["collided", "min_clearance_m", "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm",
            "nullspace_torque_integral", "max_tracking_error_m", "final_tracking_error_m", "torque_bound_violations",
            "saturated_steps", "infeasible_steps", "max_joint_speed_over_limit", "real_time_factor"]
    if metrics.get("lookahead_checks"):
        keys += ["lookahead_backup_steps", "lookahead_switches", "lookahead_checks"]
    parts = []
    for k in keys:
        v = metrics.get(k)
        parts.append(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return "\n".join(parts)


@app.command()
def run(config: Path | None = typer.Argument(None, help="experiment YAML (default: the paper's experiment)"),
        out: Path | None = typer.Option(None, "--out", help="output folder (default: results/<name>)"),
        measure: MeasureChoice | None = MeasureOpt, duration: float | None = DurationOpt, quiet: bool = QuietOpt,
        safety: bool | None = SafetyOpt, engine: EngineChoice | None = EngineOpt,
        lookahead: bool | None = LookaheadOpt,
        no_playback: bool = typer.Option(False, "--no-playback", help="skip playback.html"),
        no_plots: bool = typer.Option(False, "--no-plots", help="skip the PNG plots")) -> None:
    """Run one experiment and write trajectory.npz, metrics.json, plots and playback.html."""
    from .experiment.config import load_config
    from .experiment.run import run_experiment

    try:
        cfg = _with_engine(load_config(config), engine)
        out_dir = _out_dir(cfg, out)
        if not quiet:
            typer.echo(f"running {cfg.name} ({cfg.source}) -> {out_dir}")
        result = run_experiment(cfg, out_dir, measure.value if measure else None, duration, progress=not quiet,
                                plots=False if no_plots else None, playback=False if no_playback else None,
                                safety=safety, notices=True, lookahead=lookahead)
    except CollidabilityError as exc:
        _fail(exc)
        return
    typer.echo(f"{cfg.name} [{result.metrics['measure']}]\n{_summary(result.metrics)}")
    typer.echo(f"wrote {len(result.files)} files to {out_dir}")
    if result.error:
        typer.secho(f"error: the run stopped early: {result.error}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=1)


@app.command()
def compare(config: Path | None = typer.Argument(None, help="experiment YAML (default: the paper's experiment)"),
            out: Path | None = typer.Option(None, "--out", help="output folder (default: results/<name>_compare)"),
            measures: str | None = typer.Option(
                None, "--measures", help="comma-separated; a name with +safety runs with the safety filter on "
                "(default: collidability,min_distance,none and the config's measure +safety)"),
            duration: float | None = DurationOpt, quiet: bool = QuietOpt,
            safety: bool | None = typer.Option(None, "--safety/--no-safety",
                                               help="--safety: the filter on in every column; --no-safety: "
                                               "leave out the +safety columns"),
            engine: EngineChoice | None = EngineOpt,
            no_playback: bool = typer.Option(False, "--no-playback")) -> None:
    """Run the same scene under several measures; write comparison.json and comparison.md and Fig. 5.

    Plain columns run the paper's law alone; the +safety column adds the safety filter.
    """
    from .experiment.compare import compare_measures, default_variants
    from .experiment.config import load_config

    try:
        cfg = _with_engine(load_config(config), engine)
        out_dir = _out_dir(cfg, out, "_compare")
        names = [m.strip() for m in measures.split(",") if m.strip()] if measures else default_variants(cfg)
        if not names:
            raise CollidabilityError(f"--measures {measures!r} names no measure; give comma-separated names such as "
                                     "collidability,min_distance,none (each optionally with +safety)")
        table = compare_measures(cfg, out_dir, names, duration, progress=not quiet,
                                 playback=False if no_playback else None, safety=safety)
    except CollidabilityError as exc:
        _fail(exc)
        return
    typer.echo((out_dir / "comparison.md").read_text())
    typer.echo(f"wrote {out_dir}")
    if any(row.get("error") for row in table.values()):
        raise typer.Exit(code=1)


@app.command()
def sweep(config: Path | None = typer.Argument(None, help="base experiment YAML (default: the paper's)"),
          scenes: int = typer.Option(20, "--scenes", min=1), seed: int = typer.Option(0, "--seed", min=0),
          measures: str = typer.Option(
              "none,collidability,min_distance,collidability+safety,min_distance+safety,escape", "--controllers",
              "--measures", help="comma-separated variants: none, collidability, min_distance, any of them with "
              "+safety or +safety_task, and escape (the escape check, which tells the avoidable scenes)"),
          family: list[FamilyChoice] = typer.Option([FamilyChoice.collision_course], "--family",
                                                    help="scene family, repeatable (N scenes each)"),
          out: Path | None = typer.Option(None, "--out", help="default: results/<name>_sweep"),
          workers: int | None = typer.Option(None, "--workers", min=1, help="local processes (default: all cores)"),
          executor: ExecutorChoice = typer.Option(ExecutorChoice.local, "--executor",
                                                  help="where the runs go: local processes or a Dask cluster"),
          dask_scheduler: str | None = typer.Option(None, "--dask-scheduler", help="Dask scheduler address"),
          safety: bool | None = typer.Option(None, "--safety/--no-safety",
                                             help="--safety: every measure also with the safety filter "
                                             "(measure+safety); --no-safety: none with it"),
          engine: EngineChoice | None = EngineOpt,
          report_only: bool = typer.Option(False, "--report-only",
                                           help="run nothing: rebuild report.md and summary.json from the "
                                           "folder's results.csv"),
          quiet: bool = QuietOpt) -> None:
    """Run many randomised scenes under each measure; write results.csv and report.md."""
    import time

    from .experiment.config import load_config
    from .experiment.run_store import read_table
    from .experiment.sweep import SweepInterrupted, dask_executor, run_sweep
    from .experiment.sweep_report import write_report

    client = None
    try:
        cfg = _with_engine(load_config(config), engine)
        out_dir = _out_dir(cfg, out, "_sweep")
        names = [m.strip() for m in measures.split(",") if m.strip()]
        if not names:
            raise CollidabilityError(f"--controllers {measures!r} names no variant; give comma-separated names such "
                                     "as collidability,min_distance+safety,escape")
        if safety is True:
            names += [n + "+safety" for n in names if not n.endswith("+safety")]
        elif safety is False:
            names = [n for n in names if not n.endswith("+safety")]
        if report_only:
            stored = read_table(out_dir / "results.csv")
            rows = [r for r in stored if r["measure"] in names]
            missing = sorted(set(names) - {r["measure"] for r in rows})
            if missing:
                raise CollidabilityError(f"{out_dir / 'results.csv'} has no runs of {', '.join(missing)}; "
                                         "measures there: " + ", ".join(sorted({r["measure"] for r in stored})))
            write_report(out_dir, rows, names, cfg, scenes, seed)
            typer.echo((out_dir / "report.md").read_text())
            typer.echo(f"rebuilt {out_dir / 'report.md'} from {len(rows)} stored runs")
            return
        pool = None
        if executor == ExecutorChoice.dask or dask_scheduler:
            client, pool = dask_executor(dask_scheduler)
        started = time.perf_counter()
        rows = run_sweep(cfg, out_dir, scenes, seed, names, executor=pool, workers=workers, progress=not quiet,
                         log=None if quiet else typer.echo, families=[f.value for f in family])
        elapsed = time.perf_counter() - started
    except SweepInterrupted as exc:
        typer.secho(str(exc), fg=typer.colors.YELLOW, err=True)
        raise typer.Exit(code=130) from None
    except CollidabilityError as exc:
        _fail(exc)
        return
    finally:
        if client is not None:
            client.close()
    typer.echo((out_dir / "report.md").read_text())
    failed = sum(1 for r in rows if r.get("error"))
    typer.echo(f"wrote {out_dir} ({len(rows)} runs, {failed} failed) in {elapsed / 60:.1f} min")


@app.command()
def latency(config: Path | None = typer.Argument(None, help="experiment YAML (default: the paper's experiment)"),
            rate: float | None = typer.Option(None, "--rate", help="control rate [Hz] whose deadline is checked "
                                              "(default: 1 / simulation.dt)"),
            safety: bool | None = SafetyOpt, lookahead: bool | None = LookaheadOpt,
            measure: MeasureChoice | None = MeasureOpt, duration: float | None = DurationOpt,
            paced: bool = typer.Option(False, "--paced", help="start each step at its deadline, in real time, as "
                                       "on a robot (a concurrent look-ahead needs it to be timed as it runs)"),
            quiet: bool = QuietOpt) -> None:
    """Time ReactiveController.compute step by step on the config's scene, as your own loop calls it:
    p50, p99 and max per step, and the deadline misses at --rate. Check a machine before a robot."""
    from .experiment.config import load_config
    from .experiment.latency import measure_latency

    try:
        cfg = load_config(config)
        if not quiet:
            typer.echo(f"timing {cfg.name} ({cfg.source}) ...")
        report = measure_latency(cfg, rate, safety, lookahead, duration, measure.value if measure else None,
                                 progress=not quiet, paced=paced)
    except CollidabilityError as exc:
        _fail(exc)
        return
    typer.echo(report.table())
    for note in report.notes:
        typer.secho(f"note: {note}", fg=typer.colors.YELLOW, err=True)


@app.command("fit-ellipsoids")
def fit_ellipsoids(robot: str = typer.Argument(..., help="registry name or URDF path"),
                   out: Path | None = typer.Option(None, "--out", help="YAML file to write (default: stdout)"),
                   method: FitMethod = typer.Option(FitMethod.mvee, "--method",
                                                    help="minimum-volume ellipsoid, or the paper's spheroid (Eq. 6)"),
                   locked: str | None = typer.Option(None, "--locked-joints", help="comma-separated joints")) -> None:
    """Fit one bounding ellipsoid per link and print or save them as YAML."""
    import yaml

    from .geometry.fitting import fit_link_ellipsoids, save_ellipsoids
    from .robot import Robot

    try:
        r = Robot.load(robot, locked_joints=locked.split(",") if locked else None)
        fitted = fit_link_ellipsoids(r, method.value)
    except CollidabilityError as exc:
        _fail(exc)
        return
    if out is None:
        typer.echo(yaml.safe_dump({"robot": r.name, "frame": "link",
                                   "links": {k: e.to_dict() for k, e in fitted.items()}}, sort_keys=False))
    else:
        save_ellipsoids(out, fitted, r.name)
        typer.echo(f"wrote {len(fitted)} ellipsoids to {out}")


@app.command()
def robots() -> None:
    """List the robots known by name, and where each was found."""
    from .robot_registry import _ERD_ARMS, ROBOT_PATH_VARIABLE, registry, robot_search_folders

    specs = registry()
    for name, spec in specs.items():
        typer.echo(f"{name:16s} ee={spec.end_effector:24s} {spec.description}")
        typer.echo(f"{'':16s} {spec.source} ({spec.found_by}): {spec.urdf}")
    missing = [n for n in _ERD_ARMS if n not in specs]
    if missing:
        typer.secho(f"not found: {', '.join(missing)} (example-robot-data); add its folder to "
                    f"${ROBOT_PATH_VARIABLE}", fg=typer.colors.YELLOW, err=True)
    folders = robot_search_folders()
    typer.echo("example-robot-data found in: " + ("; ".join(f"{share} ({how})" for how, share in folders)
                                                  if folders else "nowhere"))


@app.command()
def view(result_dir: Path = typer.Argument(..., help="a folder written by 'collidability run'"),
         no_browser: bool = typer.Option(False, "--no-browser")) -> None:
    """Replay a result in a live meshcat viewer (Ctrl-C to stop)."""
    import time

    from .experiment.config import config_from_dict
    from .experiment.replay import load_result

    try:
        experiment, log = load_result(result_dir, config_from_dict)
        from .viz.playback import view_live

        url = view_live(experiment.robot, experiment.ellipsoids, log, experiment.obstacles,
                        open_browser=not no_browser,
                        regions=experiment.regions())
    except CollidabilityError as exc:
        _fail(exc)
        return
    typer.echo(f"meshcat viewer at {url} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


def main() -> None:
    try:
        app()
    except BrokenPipeError:  # pragma: no cover
        sys.exit(0)


if __name__ == "__main__":
    main()
