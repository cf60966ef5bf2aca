"""The ``pinavoid`` command line.

Exit codes: 0 success; 1 the simulation diverged and 130 it was interrupted (Ctrl-C), the partial results being
written in both cases; 2 bad input (nothing written).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from .. import __version__
from ..errors import ConfigError, PinavoidError, SimulationDiverged
from ..model import write_planar_urdf
from ..scenarios import (
    DEFAULT_SCENARIO,
    STRATEGY_NAMES,
    Scenario,
    build_simulation,
    builtin_scenarios,
    check_strategies,
    load_scenario,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2, like every other bad input
        self.exit(2, f"pinavoid: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pinavoid", description=_DESCRIPTION, epilog=_EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("--version", action="version", version=f"pinavoid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    scene = f"a built-in scenario (`pinavoid scenarios` lists them) or a TOML file (default {DEFAULT_SCENARIO})"

    run = sub.add_parser("run", help="simulate one scenario; print a summary, write metrics, trajectory and plots",
                         description="Simulate one scenario with one strategy; print a summary and write the run "
                         "folder (metrics.json, the trajectory, PNG plots).")  # fmt: skip
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=scene)
    run.add_argument("--strategy", metavar="NAME",
                     help=f"override control.strategy: {' | '.join(STRATEGY_NAMES)}")  # fmt: skip
    run.add_argument("--out", type=Path, metavar="FOLDER",
                     help="the run folder (default runs/<scenario>-<strategy>-<time>)")  # fmt: skip
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary (for scripts)")
    run.add_argument("--view", action="store_true", help="show the run live in a browser (meshcat on 127.0.0.1)")
    run.add_argument("--fast", action="store_true", help="with --view: as fast as possible, not in real time")
    run.add_argument("--replay", action="store_true",
                     help="also write replay.html, a 3-D animation that opens in a browser offline")  # fmt: skip
    run.add_argument("--dynamics", metavar="NAME", help=_DYNAMICS_HELP)
    run.add_argument("--safety", action=argparse.BooleanOptionalAction, default=None, help=_SAFETY_HELP)

    compare = sub.add_parser("compare", help="run several strategies on one scenario; a table and overlay plots",
                             description="Run several strategies on one scenario and write comparison.md, "
                             "comparison.csv and overlay plots.")  # fmt: skip
    compare.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=scene)
    compare.add_argument(
        "--strategies", default=",".join(STRATEGY_NAMES), metavar="NAMES",
        help=f"comma-separated strategies (default {','.join(STRATEGY_NAMES)})",
    )  # fmt: skip
    compare.add_argument("--out", type=Path, metavar="FOLDER",
                         help="output folder (default runs/compare-<scenario>-<time>)")  # fmt: skip
    compare.add_argument("--quiet", action="store_true", help="no progress bar and no table on stdout")
    compare.add_argument("--dynamics", metavar="NAME", help=_DYNAMICS_HELP)
    compare.add_argument("--safety", action=argparse.BooleanOptionalAction, default=None, help=_COMPARE_SAFETY_HELP)

    sweep = sub.add_parser("sweep", help="run a grid of scenario fields x strategies on Dask; a table, heat maps",
                           description="Run a grid of scenario fields x strategies on Dask (a LocalCluster, or "
                           "--scheduler); write each point as it ends, sweep.md/.csv and heat maps.")  # fmt: skip
    sweep.add_argument("scenario", help="a built-in scenario (`pinavoid scenarios` lists them) or a scenario file")
    sweep.add_argument(
        "--param", action="append", default=[], metavar="PATH=V1,V2,...", required=True,
        help="a swept scenario field and its values, e.g. control.Kn=3,10,30,100,300 (repeat for a grid)",
    )  # fmt: skip
    sweep.add_argument("--strategies", metavar="NAMES",
                       help="comma-separated strategies (default: the scenario's control.strategy)")  # fmt: skip
    sweep.add_argument("--out", type=Path, metavar="FOLDER", help="output folder (default runs/sweep-<scenario>)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (default: a LocalCluster)")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="LocalCluster worker processes (default: this machine's cores)")  # fmt: skip
    sweep.add_argument("--resume", action="store_true", help="skip the points already written in --out")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar and no table on stdout")

    still = sub.add_parser("snapshot", help="a PNG of the browser viewer at one instant of a run (headless Chromium)")
    still.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=scene)
    still.add_argument("--strategy", metavar="NAME",
                       help=f"override control.strategy: {' | '.join(STRATEGY_NAMES)}")  # fmt: skip
    still.add_argument("--time", type=float, default=None, metavar="SECONDS",
                       help="instant to show [s] (default: the end of the run)")  # fmt: skip
    still.add_argument("-o", "--output", type=Path, default=Path("viewer.png"), metavar="PNG",
                       help="file to write (default viewer.png)")  # fmt: skip
    still.add_argument("--safety", action=argparse.BooleanOptionalAction, default=None, help=_SAFETY_HELP)

    sub.add_parser(
        "warm-up", help="compile every kernel now (once per machine; for container images, CI, cluster workers)",
        description="Compile (or load from numba's cache) every kernel pinavoid's runs use, and print the time it "
        "took and where the cache is. A later process on this machine then compiles nothing. numba keys its cache "
        "on the CPU model and features and on the sources' times: an image warmed on one CPU compiles again on "
        "another. NUMBA_CACHE_DIR moves the cache (it must be writable).",
    )  # fmt: skip
    sub.add_parser("scenarios", help="list the built-in scenarios and what each shows")
    sub.add_parser("robots", help="list the example-robot-data arms usable as robot.model")
    schema = sub.add_parser(
        "schema", help="print the JSON Schema of a scenario file (for an editor's completion and checks)",
        description="Print the JSON Schema (draft 7, the draft taplo / Even Better TOML reads) of a scenario file, "
        "generated from the loader's schema. It is necessary, not sufficient: the rules that join fields stay the "
        "loader's. Point an editor at it with a `#:schema ./scenario.schema.json` line at the top of a TOML file.",
    )  # fmt: skip
    schema.add_argument("--markdown", action="store_true",
                        help="print the scenario reference page (docs/scenario-reference.md) instead")  # fmt: skip
    schema.add_argument("-o", "--output", type=Path, metavar="FILE", help="write it to FILE instead of stdout")

    urdf = sub.add_parser("planar-urdf", help="write the URDF of an n-R planar arm (the paper's link parameters)")
    urdf.add_argument("n", type=int, help="number of revolute joints")
    urdf.add_argument("-o", "--output", type=Path, help="file to write (default planar<n>.urdf)")
    urdf.add_argument("--link-length", type=float, default=1.0, help="link length [m] (default 1.0)")
    urdf.add_argument("--link-mass", type=float, default=1.0, help="link mass [kg] (default 1.0)")
    urdf.add_argument("--link-radius", type=float, default=0.05, help="collision radius [m] (default 0.05)")
    urdf.add_argument("--tip-mass", type=float, default=1.0, help="load at the tip [kg] (default 1.0)")
    return parser


def _check_out(path: Path, field: str = "--out", folder: bool = True) -> None:
    """Fail before any work if ``path`` cannot be created as a folder (or, ``folder=False``, written as a file)."""
    if path.exists():
        if path.is_dir() != folder:
            raise ConfigError(field, f"{path} exists and is {'not a folder' if folder else 'a folder'}")
        target = path
    else:
        target = path.parent
        while not target.exists():
            target = target.parent
        if not target.is_dir():
            raise ConfigError(field, f"{target} is a file, so {path} cannot be created")
    if not os.access(target, os.W_OK):
        raise ConfigError(field, f"{target} is not writable")


_DESCRIPTION = """\
On-line obstacle avoidance for kinematically redundant robots: a robot follows a path with its
task frame while its other joints move away from obstacles (the velocity and force strategies of
Nemec & Zlajpah). A scenario (a TOML file, or a built-in one) gives the robot, the path, the
obstacles, the controller and the simulation."""

_EPILOG = """\
first steps:
  pinavoid run                          the paper's scene (paper-fig2) with the force strategy
  pinavoid run --strategy none          the same without avoidance: the arm passes through
  pinavoid run panda-pole --replay      a Panda arm; replay.html is a 3-D animation
  pinavoid scenarios                    the built-in scenarios
  pinavoid schema > scenario.schema.json   completion for your own scenario files

exit codes: 0 success, 1 a simulation diverged (partial results written), 2 bad input (one line
naming the field and what it allows; nothing written), 130 interrupted (the steps done written).
docs: docs/getting-started.md in the repository (or `mkdocs serve` there)."""

#: the --dynamics option of run and compare
_DYNAMICS_HELP = ("override sim.dynamics: compiled (the default: pinavoid's kernels and, where the scene allows it, "
                  "the compiled loop, compiled once a machine) | pinocchio (Pinocchio's calls and the per-step "
                  "loop: the reference, the same run to round-off, several times slower)")  # fmt: skip

#: the --safety option of run, compare and snapshot
_SAFETY_HELP = ("override safety.enabled: the safety filter after Eq. 15 (effort limits, viable joint bounds, "
                "distance barriers; docs/safety.md), or --no-safety without it")  # fmt: skip


#: the --safety option of compare
_COMPARE_SAFETY_HELP = ("run each strategy without and with the safety filter (rows and folders <strategy> and "
                        "<strategy>+safety: what the task gave up for safety); --no-safety: every run without it "
                        "(default: the scenario's safety.enabled)")  # fmt: skip


def _scenario(args: argparse.Namespace) -> Scenario:
    """The scenario the command names, with ``--dynamics`` and ``--safety`` applied."""
    scenario = load_scenario(args.scenario)
    dynamics = getattr(args, "dynamics", None)
    if dynamics is not None:
        scenario = scenario.with_overrides(sim={"dynamics": dynamics})
    safety = getattr(args, "safety", None)
    return scenario if safety is None else scenario.with_overrides(safety={"enabled": safety})


def _run(args: argparse.Namespace) -> int:
    from ..results import write_run

    scenario = _scenario(args)
    sim = build_simulation(scenario, args.strategy)
    strategy = sim.meta["strategy"]
    out = args.out or Path("runs") / f"{scenario.name}-{strategy}-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out(out)
    sim.check_log(out / "trajectory")  # a refused run (exit 2) leaves the folder as it was
    bar = None
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=sim.steps, unit="step", desc=f"{scenario.name} [{strategy}]", leave=False, file=sys.stderr)

        def progress(done: int, total: int) -> None:
            bar.update(done - bar.n)

    status = 0
    server = None
    observe = None
    if args.view:
        from ..viz import LiveView, MeshcatServer, SceneViewer

        server = MeshcatServer().start()
        print(f"viewer: {server.web_url}", file=sys.stderr, flush=True)
        viewer = SceneViewer(sim, server.visualizer())
        observe = LiveView(viewer, realtime=not args.fast)
    for stale in ("metrics.json", "trajectory.npz"):  # an earlier run's results in this folder go: none can pass for
        (out / stale).unlink(missing_ok=True)  # this run's if it dies before writing its own
    try:
        # the log goes to the folder in blocks as the run goes (memory stays flat; a killed run keeps its blocks)
        result = sim.run(progress=progress, observe=observe, log_dir=out / "trajectory")
    except SimulationDiverged as exc:
        result = exc.result
        status = 1
    except KeyboardInterrupt:
        if sim.partial_result is None:
            raise
        result = sim.partial_result
        status = 130
    finally:
        if bar is not None:
            bar.close()
        if server is not None:
            server.stop()
    write_run(result, out, scene=sim, plots=not args.no_plots)
    if args.replay:
        from ..viz import write_replay

        tmp = out / ".replay.html.tmp"
        write_replay(sim, result, tmp)
        tmp.replace(out / "replay.html")
    m = result.metrics()
    if status:
        print(f"pinavoid: error: {result.meta['error']}; partial results ({m['steps']} steps) in {out}",
              file=sys.stderr)  # fmt: skip
        return status
    if not args.quiet:
        why = result.meta.get("loop_reason") if result.meta.get("loop") == "per-step" else None
        print(summary(scenario.name, strategy, m, out, why, result.meta))
        beyond = bool(m.get("max_joint_limit_violation_rad")) or any(
            (m.get(name) or 0.0) > 1.0 for name in ("max_velocity_ratio", "max_effort_ratio"))  # fmt: skip
        # (the planar arms' limits are placeholders; the log is read again only when the metrics saw a limit left)
        if beyond and result.meta.get("real_limits") and result.meta.get("safety") is None:
            from ..sim.result import limit_excursions

            excursions = limit_excursions(result)
            if excursions:
                print(f"  warning: the run left the robot's limits: {'; '.join(excursions)}; --safety holds them")
    return status


def summary(name: str, strategy: str, m: dict, out: Path, per_step: str | None = None, meta: dict | None = None) -> str:
    """The lines ``pinavoid run`` prints for the metrics ``m`` of a finished run (the figures that apply):
    ``per_step`` says why the run took the per-step loop, not the compiled one, ``meta`` is the run's
    (:attr:`~pinavoid.sim.Result.meta`: whether the plant saturates torques, its contact model)."""
    meta = meta or {}
    factor = m["realtime_factor"]
    pace = f"{factor:.1f}x faster than real time" if factor >= 1.0 else f"{1.0 / factor:.1f}x slower than real time"
    lines = [f"{name} [{strategy}]: {m['sim_time_s']:.2f} s simulated ({m['steps']} control steps of "
             f"{m['dt_s'] * 1e3:g} ms) in {m['wall_time_s']:.2f} s, {pace}"]  # fmt: skip
    if per_step:
        lines.append(f"  ran the per-step loop, not the compiled one: {per_step}")
    clearance = []
    if m["min_clearance_m"] is not None:
        clearance.append(f"min clearance to the obstacles {m['min_clearance_m']:+.4f} m, {m['contact_steps']} steps "
                         "in contact")  # fmt: skip
    else:
        clearance.append("no obstacles")
    if m["min_self_clearance_m"] is not None:
        clearance.append(f"min self-clearance {m['min_self_clearance_m']:+.4f} m, {m['self_contact_steps']} steps "
                         "in self-contact")  # fmt: skip
    lines.append("  avoidance (a clearance < 0 is a penetration): " + "; ".join(clearance))
    if meta.get("contact") == "compliant" and m.get("max_contact_force_N") is not None:
        lines.append(f"  contact in the plant: peak force {m['max_contact_force_N']:.1f} N, impulse "
                     f"{m['contact_impulse_Ns']:.2f} N s, deepest penetration "
                     f"{m['max_penetration_m'] * 1e3:.2f} mm")  # fmt: skip
    task = (f"  task: tracking error max {m['max_tracking_error_m'] * 1e3:.2f} mm, rms "
            f"{m['rms_tracking_error_m'] * 1e3:.2f} mm")  # fmt: skip
    if m["max_orientation_error_deg"] is not None:
        task += f"; orientation error max {m['max_orientation_error_deg']:.3f} deg"
    lines.append(task + f"; mean manipulability sqrt(det(J J^T)) {m['mean_manipulability']:.2f}")
    effort = [f"max |tau| {m['max_abs_torque_Nm']:.0f} N m"]
    if m["max_effort_ratio"] is not None:
        ratio = f"max |tau|/tau_max {m['max_effort_ratio']:.2f}"
        if meta.get("saturate"):
            effort.append(f"{ratio} before saturation ({m['saturated_steps']} steps saturated at the effort limits)")
        elif m["max_effort_ratio"] > 1.0:
            effort.append(f"{ratio} (saturation off: robot.saturate = false, applied as commanded)")
        else:
            effort.append(f"{ratio} (saturation off: robot.saturate = false)")
    if m["min_joint_limit_margin_rad"] is not None and m["max_joint_limit_violation_rad"]:
        effort.append(f"joint limits exceeded by up to {m['max_joint_limit_violation_rad']:.3f} rad")
    lines.append("  torques: " + ", ".join(effort))
    if m.get("safety_active_steps") is not None:
        lines.append(f"  safety filter: {m['safety_active_steps']} steps with a constraint active, "
                     f"{m['safety_infeasible_steps']} relaxed (a barrier or a joint bound gave way), largest "
                     f"correction |tau - tau_strategy| {m['max_abs_safety_correction_Nm']:.3g} N m")  # fmt: skip
    lines.append(f"  results in {out} (metrics.json; in Python, pinavoid.load_result(folder))")
    return "\n".join(lines)


def _compare(args: argparse.Namespace) -> int:
    from ..experiments.compare import run_strategies, write_comparison

    scenario = _scenario(args)
    strategies = check_strategies(args.strategies)
    out = args.out or Path("runs") / f"compare-{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out(out)
    bar = None
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=0, unit="step", desc=scenario.name, leave=False, file=sys.stderr)
        current = [""]

        def progress(name: str, done: int, total: int) -> None:
            if current[0] != name:
                current[0] = name
                bar.set_description(f"{scenario.name} [{name}]")
                bar.reset(total=total)
            bar.update(done - bar.n)

    try:  # --safety: each strategy without and with the filter; --no-safety: every run without it (_scenario)
        runs = run_strategies(scenario, strategies, progress, safety=bool(args.safety))
    finally:
        if bar is not None:
            bar.close()
    write_comparison(runs, out, scenario)
    if not args.quiet:
        print((out / "comparison.md").read_text())  # the table just written, not computed a second time
        print(f"results in {out}")
    return 1 if any(r.meta.get("status") != "ok" for _, _, r in runs) else 0


def _sweep(args: argparse.Namespace) -> int:
    from ..experiments.sweep import parse_param, sweep

    scenario = load_scenario(args.scenario)
    params = [parse_param(text) for text in args.param]
    paths = [p.path for p in params]
    if len(set(paths)) != len(paths):
        raise ConfigError("--param", f"a field is given twice: {', '.join(paths)}")
    strategies = check_strategies(args.strategies or scenario.strategy)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {args.workers}")
    out = args.out or Path("runs") / f"sweep-{scenario.name}"
    _check_out(out)
    bar = None
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=0, unit="point", desc=f"sweep {scenario.name}", file=sys.stderr)

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

    try:
        records = sweep(scenario, params, strategies, out, scheduler=args.scheduler, workers=args.workers,
                        resume=args.resume, progress=progress)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        print((out / "sweep.md").read_text())
        print(f"results in {out}")
    for r in records:
        if r["metrics"].get("status") == "failed":
            point = ", ".join(f"{k}={v}" for k, v in r["params"].items())
            print(f"pinavoid: point [{r['strategy']}] {point} failed: {r['metrics']['error']}", file=sys.stderr)
    return 1 if any(r["metrics"].get("status") != "ok" for r in records) else 0


def _snapshot(args: argparse.Namespace) -> int:
    from ..viz import snapshot

    scenario = _scenario(args)
    sim = build_simulation(scenario, args.strategy)
    _check_out(args.output, "--output", folder=False)
    duration = sim.steps * sim.dt
    t = duration if args.time is None else args.time
    if not 0.0 <= t <= duration:
        raise ConfigError("--time", f"must be within the run, 0 to {duration:g} s, got {t:g}")
    try:
        result = sim.run()
    except SimulationDiverged as exc:
        result = exc.result
    k = min(round(t / sim.dt), result.steps - 1)
    barriers = result.arrays.get("safety_barriers")  # with the filter: the links whose barrier binds glow
    snapshot(sim, result.q[k], k * sim.dt, args.output, barriers=None if barriers is None else barriers[k])
    print(args.output)
    return 0


def _schema(args: argparse.Namespace) -> int:
    if args.markdown:
        from ..scenarios.reference import reference_markdown

        text = reference_markdown()
    else:
        from ..scenarios.json_schema import json_schema_text

        text = json_schema_text()
    if args.output is None:
        sys.stdout.write(text)
        return 0
    _check_out(args.output, "--output", folder=False)
    args.output.write_text(text)
    print(args.output)
    return 0


def _exit_on(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def _warm_up() -> int:
    from ..experiments.warm import warm_up_all

    done = warm_up_all()
    what = f"{done.compiled} kernels compiled" if done.compiled else "every kernel was in the cache"
    print(f"pinavoid: kernels ready in {done.seconds:.1f} s ({what}); numba's cache: {done.cache}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinavoid`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    from .. import _jit

    # the one line that says kernels are compiling (on stderr), not with --quiet
    _jit.set_compile_notice(None if getattr(args, "quiet", False) else "stderr")
    # SIGTERM / SIGHUP end the command like an exception, so a live viewer's server is stopped on the way out
    import signal

    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name) and signal.getsignal(getattr(signal, name)) in (signal.SIG_DFL, None):
            signal.signal(getattr(signal, name), _exit_on)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "compare":
            return _compare(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "snapshot":
            return _snapshot(args)
        if args.command == "warm-up":
            return _warm_up()
        if args.command == "scenarios":
            for name in builtin_scenarios():
                print(f"{name}: {load_scenario(name).config['description']}")
            return 0
        if args.command == "schema":
            return _schema(args)
        if args.command == "robots":
            from ..model import EXAMPLE_ROBOTS, example_robot_names, load_example_robot

            for name in example_robot_names():
                entry = EXAMPLE_ROBOTS[name]
                robot = load_example_robot(name)
                locked = f", locked {', '.join(entry.locked_joints)}" if entry.locked_joints else ""
                print(f"{name}: {robot.nv} joints{locked}; task frame {entry.task_frame}; q0 "
                      f"{entry.reference or 'custom'}; {entry.description}")  # fmt: skip
            return 0
        if args.command == "planar-urdf":
            path = args.output or Path(f"planar{args.n}.urdf")
            _check_out(path, "--output", folder=False)
            write_planar_urdf(
                path, args.n, link_length=args.link_length, link_mass=args.link_mass,
                link_radius=args.link_radius, tip_mass=args.tip_mass,
            )  # fmt: skip
            print(path)
            return 0
    except PinavoidError as exc:
        print(f"pinavoid: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written
        where = f" {exc.filename}" if exc.filename else ""
        print(f"pinavoid: error: cannot access{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pinavoid: interrupted", file=sys.stderr)
        return 130
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
