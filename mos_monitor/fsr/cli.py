"""``fsr``: feasible stability regions: maps, optimal-control checks, sensitivity, thresholds.

Synopsis::

    fsr map         [--profile P ...] [common options]   → DIR/P_fsr_map.csv, DIR/P_fsr_map.png
    fsr verify      [--profile P ...] [--model M ...] [--dt S] [--tail S] [--first-order]
                    [--tolerance MM] [common options]    → DIR/fsr_verify.csv, DIR/fsr_verify.png
    fsr sensitivity [--points N] [common options]        → DIR/fsr_sensitivity.csv, .png
    fsr threshold   [--profile P ...] [--com X] [--no-verify] [common options]
                                                         → DIR/fsr_threshold.csv + a table

    common options: [--params-file FILE ...] [--profiles FILE ...] [-o DIR] [--axis A]
                    [--com-norms LIST] [--time-steps N] [-j N] [--force] [--no-figure] [-q]

The subject and the static BoS come from the node's parameters file (``--params-file``, as for
``replay``; default ``config/mos_monitor.yaml``), the profiles from its ``profiles_file`` plus
the package's ``config/fsr_profiles.yaml`` (or from ``--profiles``). docs/fsr.md explains the
outputs and the figures.

Exit codes: 0 ok; 2 usage or configuration error; 3 a check failed (``verify``: an error above
``--tolerance``; ``threshold``: the solver's scale differs from the closed form by more than
1e-4 relative); 5 an output exists (use ``--force``) or cannot be written; 1 an internal error;
130 interrupted.
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import replace
import math
from pathlib import Path
import signal
import sys
import traceback
from typing import Optional, Sequence, TextIO

from . import grid, sensitivity, threshold
from .config import Configuration, load_configuration, profile_axis, quiet_stance_com
from .ocp import ACCURATE, FIRST_ORDER
from .parallel import Progress
from ..io.atomic import AtomicFile, OutputError
from ..model import AXES, AxisSchedule, ConfigurationError, PerturbationProfile
from ..model import fsr as analytic

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_CHECK, EXIT_OUTPUT = 0, 1, 2, 3, 5
EXIT_INTERRUPTED = 130
_PROG = "fsr"

#: The profiles ``verify`` checks by default (those of them that the profiles files define).
VERIFY_PROFILES = ("sim_i", "sim_ii", "sim_iii", "fsr_three_pulse", "fsr_sinusoid")
#: ``threshold``: largest accepted |solver − analytic| / analytic.
THRESHOLD_RTOL = 1e-4


class UsageError(Exception):
    """Bad command line (exit 2)."""


# -- the command line -----------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):

    def error(self, message: str) -> None:  # exit 2 with one line, no traceback
        raise UsageError(message)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}")
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def _positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    common.add_argument("--params-file", action="append", default=[], metavar="FILE",
                        help="parameters YAML of the node, for the subject and the BoS "
                             "(default: the package's config/mos_monitor.yaml); may be "
                             "repeated, later files win")
    common.add_argument("--profiles", action="append", default=[], metavar="FILE",
                        help="perturbation profiles YAML (default: the parameters' "
                             "profiles_file and the package's config/fsr_profiles.yaml); may "
                             "be repeated, later files win")
    common.add_argument("-o", "--out", default="fsr_out", metavar="DIR",
                        help="output directory (default: ./fsr_out)")
    common.add_argument("--axis", choices=("auto",) + AXES, default="auto",
                        help="axis of the profiles (default: the one a profile moves, else "
                             "sagittal); frontal: positive = left, BoS = bos.left/bos.right")
    common.add_argument("--com-norms", type=_floats, default=analytic.PAPER_COM_NORMS,
                        metavar="LIST", help="normalized CoM positions (μmax − x)/ℓ_BoS of the "
                        "grid (default: the paper's 0,0.25,...,1.5)")
    common.add_argument("--time-steps", type=_positive(int), default=analytic.PAPER_TIME_STEPS,
                        metavar="N", help="initial times per profile: first to last "
                        "acceleration in N steps (default: the paper's tenths, 10)")
    common.add_argument("-j", "--jobs", type=_positive(int), default=1, metavar="N",
                        help="processes for the linear programs (default 1)")
    common.add_argument("--force", action="store_true", help="replace existing outputs")
    common.add_argument("--no-figure", action="store_true", help="do not draw figures")
    common.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bar; print only results and errors")

    p = _Parser(prog=_PROG, description=(
        "Feasible stability regions of the inverted pendulum on a moving platform (Inkol & "
        "Vallis 2019): analytic maps (Fig. 2B), their verification by optimal control (Fig. "
        "2C), the NSh - Sh sensitivity study (Fig. 3) and step thresholds for planning."),
        epilog="Exit codes: 0 ok, 2 usage/configuration, 3 a check failed, 5 output exists or "
               "unwritable, 1 internal error, 130 interrupted. See docs/fsr.md.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    m = sub.add_parser("map", parents=[common], help="analytic FSR edges on the paper's grid "
                       "(CSV + Fig. 2B)")
    m.add_argument("--profile", action="append", default=[], metavar="NAME",
                   help="profile to map (repeatable; default: every profile)")
    m.add_argument("--figure-model", choices=("hof", "nsh", "sh"), default="nsh",
                   help="model of the Fig. 2B surface (default nsh, as in the paper)")

    v = sub.add_parser("verify", parents=[common], help="analytic vs optimal-control FSR "
                       "(CSV + Fig. 2C)")
    v.add_argument("--profile", action="append", default=[], metavar="NAME",
                   help="profile to verify (repeatable; default: " + ", ".join(VERIFY_PROFILES)
                        + ", those defined)")
    v.add_argument("--model", action="append", choices=("hof", "nsh", "sh"), default=[],
                   help="model (repeatable; default nsh and sh)")
    v.add_argument("--dt", type=_positive(float), default=ACCURATE.dt, metavar="S",
                   help=f"largest step of the transcription, s (default {ACCURATE.dt})")
    v.add_argument("--tail", type=_positive(float), default=ACCURATE.tail, metavar="S",
                   help="the horizon ends this long after the perturbation, s (default "
                        f"{ACCURATE.tail})")
    v.add_argument("--first-order", action="store_true",
                   help="also solve with the paper's first-order transcription (Euler, "
                        f"{FIRST_ORDER.dt * 1000:g} ms, t_f = onset + {FIRST_ORDER.final_time:g}"
                        " s) into fsr_verify_first_order.csv and a second Fig. 2C panel")
    v.add_argument("--tolerance", type=_positive(float), default=grid.TOLERANCE_MM,
                   metavar="MM", help="largest accepted |error|, mm (default "
                   f"{grid.TOLERANCE_MM}); above it the exit code is 3")

    s = sub.add_parser("sensitivity", parents=[common], help="NSh - Sh FSR difference over "
                       "Table 3's sweeps (CSV + Fig. 3)")
    s.add_argument("--points", type=_positive(int), default=sensitivity.POINTS, metavar="N",
                   help=f"time points per setting in [0, Df] (default {sensitivity.POINTS})")

    t = sub.add_parser("threshold", parents=[common], help="step thresholds of the profiles "
                       "(CSV + table)")
    t.add_argument("--profile", action="append", default=[], metavar="NAME",
                   help="profile (repeatable; default: every profile)")
    t.add_argument("--com", type=float, default=None, metavar="X",
                   help="CoM position standing still, m in the platform frame along the axis "
                        "(default: the quiet stance, 0.06 m sagittal, 0 frontal)")
    t.add_argument("--no-verify", action="store_true",
                   help="do not check the thresholds with the optimal-control solver")
    return p


# -- outputs --------------------------------------------------------------------------------------

def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else
                                                         "-inf" if value < 0 else "nan")
    return str(value)


class Outputs:
    """The command's output files: refused up front if they exist, committed together."""

    def __init__(self, out_dir: Path, names: Sequence[str], *, force: bool) -> None:
        self.paths = [out_dir / n for n in names]
        self.force = force
        self.files: list[AtomicFile] = []
        if not force:
            existing = [str(p) for p in self.paths if p.exists()]
            if existing:
                raise OutputError("outputs exist already (use --force to replace them): "
                                  + ", ".join(existing))

    def open_file(self, name: str, *, binary: bool = False) -> AtomicFile:
        path = next(p for p in self.paths if p.name == name)
        f = AtomicFile(path, force=self.force, binary=binary)
        self.files.append(f)
        return f

    def csv(self, name: str, columns: Sequence[str], rows) -> None:
        f = self.open_file(name)
        w = csv.writer(f.f, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(v) for v in row])

    def commit(self) -> list[str]:
        done = []
        try:
            for f in self.files:
                done.append(str(f.commit()))
        except (OSError, OutputError):
            self.abort()
            raise
        return done

    def abort(self) -> None:
        for f in self.files:
            f.abort()


# -- the commands ---------------------------------------------------------------------------------

def _select(config: Configuration, names: Sequence[str]) -> dict[str, PerturbationProfile]:
    unknown = [n for n in names if n not in config.profiles]
    if unknown:
        raise UsageError(f"unknown profile {unknown[0]!r}; known: {', '.join(config.profiles)}")
    return {n: config.profiles[n] for n in (names or config.profiles)}


def _subject_caption(config: Configuration, axis: str) -> str:
    s, b = config.subject, config.bounds[axis]
    return (f"subject {s.height:g} m, {s.total_mass:g} kg (ℓ = {s.ell:.3f} m, h = "
            f"{s.ankle_height:.3f} m, m_f = {s.feet_mass:.2f} kg); BoS {axis} "
            f"[{b.lower:g}, {b.upper:g}] m")


def cmd_map(args, config: Configuration, outputs_for, stdout: TextIO) -> int:
    profiles = _select(config, args.profile)
    names = [f"{n}_fsr_map.csv" for n in profiles]
    if not args.no_figure:
        names += [f"{n}_fsr_map.png" for n in profiles]
    outputs = outputs_for(names)
    from . import figures
    for name, profile in profiles.items():
        axis = profile_axis(profile, args.axis)
        schedule, bounds = profile.axis(axis), config.bounds[axis]
        times, _ = analytic.paper_grid(schedule=schedule, time_steps=args.time_steps)
        fmap = grid.fsr_map(subject=config.subject, bounds=bounds, schedule=schedule,
                            times=times, com_norms=args.com_norms)
        rows = fmap.rows()
        outputs.csv(f"{name}_fsr_map.csv", grid.map_columns(), rows)
        if not args.no_figure:
            figures.draw_map(outputs.open_file(f"{name}_fsr_map.png", binary=True).f, name=name,
                             subject=config.subject, bounds=bounds, schedule=schedule,
                             grid=fmap, axis=axis, model=args.figure_model,
                             caption=_subject_caption(config, axis))
        if not args.quiet:
            print(f"{name} ({axis}): {len(rows)} grid points, t {times[0]:g} to "
                  f"{times[-1]:g} s", file=stdout)
    return EXIT_OK


def _verify_table(rows: Sequence[grid.VerifyRow], title: str) -> list[str]:
    worst = grid.max_errors(rows)
    models = list(dict.fromkeys(m for _, m in worst))
    profiles = list(dict.fromkeys(p for p, _ in worst))
    lines = [title, "  " + f"{'profile':18s}" + "".join(f"{m + ' (mm)':>14s}" for m in models)]
    for p in profiles:
        lines.append("  " + f"{p:18s}" + "".join(
            f"{worst[(p, m)]:14.3g}" if (p, m) in worst else f"{'':14s}" for m in models))
    return lines


def cmd_verify(args, config: Configuration, outputs_for, stdout: TextIO) -> int:
    if args.profile:
        profiles = _select(config, args.profile)
    else:
        defaults = [n for n in VERIFY_PROFILES if n in config.profiles]
        profiles = _select(config, defaults)
    models = tuple(dict.fromkeys(args.model)) or grid.VERIFY_MODELS
    names = ["fsr_verify.csv"] + (["fsr_verify_first_order.csv"] if args.first_order else [])
    if not args.no_figure:
        names.append("fsr_verify.png")
    outputs = outputs_for(names)
    transcription = replace(ACCURATE, dt=args.dt, tail=args.tail)
    runs = [(transcription, "fsr_verify.csv")]
    if args.first_order:
        runs.append((FIRST_ORDER, "fsr_verify_first_order.csv"))
    by_axis: dict[str, dict[str, AxisSchedule]] = {}
    for name, profile in profiles.items():
        axis = profile_axis(profile, args.axis)
        by_axis.setdefault(axis, {})[name] = profile.axis(axis)
    n_lp = sum(len(models) * len(args.com_norms)
               * len(analytic.paper_grid(schedule=sch, time_steps=args.time_steps)[0])
               for schedules in by_axis.values() for sch in schedules.values())
    results = []
    for tr, csv_name in runs:
        progress = Progress(n_lp, f"verify ({tr.scheme})", enabled=not args.quiet)
        rows: list[grid.VerifyRow] = []
        try:
            for axis, schedules in by_axis.items():
                rows += grid.verify(subject=config.subject, bounds=config.bounds[axis],
                                    schedules=schedules, models=models, transcription=tr,
                                    com_norms=args.com_norms, time_steps=args.time_steps,
                                    jobs=args.jobs, progress=progress)
        finally:
            progress.close()
        outputs.csv(csv_name, grid.VERIFY_COLUMNS, rows)
        results.append((tr, rows))
    (tr, rows), first = results[0], (results[1] if len(results) > 1 else None)
    worst = max((abs(r.error_mm) for r in rows), default=0.0)
    lines = _verify_table(rows, f"max |numerical − analytic| / Ω of the upper FSR edge "
                                f"({tr.describe()}):")
    if first is not None:
        lines += _verify_table(first[1], f"the paper's first-order transcription "
                                         f"({first[0].describe()}):")
    ok = worst <= args.tolerance
    lines.append(f"max |error| {worst:.3g} mm: {'within' if ok else 'ABOVE'} the tolerance "
                 f"{args.tolerance:g} mm")
    print("\n".join(lines), file=stdout)
    if not args.no_figure:
        from . import figures
        figures.draw_verification(
            outputs.open_file("fsr_verify.png", binary=True).f, rows=rows,
            caption=f"analytic vs optimal control ({tr.describe()})",
            first_order=first[1] if first else None,
            first_order_caption=f"first order ({first[0].describe()})" if first else "")
    return EXIT_OK if ok else EXIT_CHECK


def cmd_sensitivity(args, config: Configuration, outputs_for, stdout: TextIO) -> int:
    names = ["fsr_sensitivity.csv"] + ([] if args.no_figure else ["fsr_sensitivity.png"])
    outputs = outputs_for(names)
    bounds = config.bounds["sagittal"]
    rows = sensitivity.sensitivity(subject=config.subject, bounds=bounds, points=args.points)
    outputs.csv("fsr_sensitivity.csv", sensitivity.SENSITIVITY_COLUMNS, rows)
    lines = ["NSh − Sh difference of the upper FSR edge, v+/ω (mm), over [0, Df]:",
             f"  {'sweep':18s}{'value':>7s}{'median':>9s}{'min':>9s}{'max':>9s}{'spread':>9s}"]
    for s in sensitivity.summarize(rows):
        lines.append(f"  {s.sweep:18s}{s.value:7g}{s.median:9.3f}{s.minimum:9.3f}"
                     f"{s.maximum:9.3f}{s.spread:9.3f}")
    print("\n".join(lines), file=stdout)
    if not args.no_figure:
        from . import figures
        figures.draw_sensitivity(outputs.open_file("fsr_sensitivity.png", binary=True).f,
                                 rows=rows,
                                 caption="NSh − Sh, Table 3 sweeps; "
                                 + _subject_caption(config, "sagittal"))
    return EXIT_OK


def _threshold_table(rows: Sequence[threshold.ThresholdRow], checked: bool) -> list[str]:
    head = f"  {'profile':18s}{'axis':10s}{'model':7s}{'CoM (m)':>9s}{'scale':>11s}  {'side':9s}"
    if checked:
        head += f"{'solver':>11s}{'rel. diff.':>12s}"
    lines = ["step thresholds: the smallest scale of each profile's accelerations at which "
             "standing still at the onset", "needs a step (an optimal ankle strategy alone "
             "can no longer bring the CoM to rest):", head]
    for r in rows:
        line = (f"  {r.profile:18s}{r.axis:10s}{r.model:7s}{r.com_m:9.3f}{r.scale:11.4f}  "
                f"{r.side:9s}")
        if checked:
            rel = r.relative_difference
            line += (f"{r.solver_scale:11.4f}{rel:12.1e}" if math.isfinite(r.solver_scale)
                     else f"{'-':>11s}{'-':>12s}")
        lines.append(line)
    return lines


def cmd_threshold(args, config: Configuration, outputs_for, stdout: TextIO) -> int:
    profiles = _select(config, args.profile)
    outputs = outputs_for(["fsr_threshold.csv"])
    tasks = []
    for name, profile in profiles.items():
        axis = profile_axis(profile, args.axis)
        x = args.com if args.com is not None else quiet_stance_com(axis)
        for model in threshold.THRESHOLD_MODELS:
            tasks.append(threshold.ThresholdTask(
                name, axis, config.subject, config.bounds[axis], profile.axis(axis), model,
                float(x), not args.no_verify, ACCURATE))
    progress = Progress(len(tasks), "threshold", enabled=not args.quiet and not args.no_verify)
    try:
        rows = threshold.thresholds(tasks=tasks, jobs=args.jobs, progress=progress)
    finally:
        progress.close()
    outputs.csv("fsr_threshold.csv", threshold.THRESHOLD_COLUMNS,
                [(r.profile, r.model, r.com_m, r.scale) for r in rows])
    print("\n".join(_threshold_table(rows, not args.no_verify)), file=stdout)
    bad = [r for r in rows if math.isfinite(r.relative_difference)
           and abs(r.relative_difference) > THRESHOLD_RTOL]
    if bad:
        print(f"{_PROG}: the solver's threshold differs by more than {THRESHOLD_RTOL:g} "
              f"(relative) for: " + ", ".join(f"{r.profile}/{r.model}" for r in bad),
              file=stdout)
        return EXIT_CHECK
    return EXIT_OK


COMMANDS = {"map": cmd_map, "verify": cmd_verify, "sensitivity": cmd_sensitivity,
            "threshold": cmd_threshold}


def run(argv: Sequence[str], stdout: Optional[TextIO] = None,
        stderr: Optional[TextIO] = None) -> int:
    """Run the whole command; return the exit code."""
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr

    def err(text: str) -> None:
        print(f"{_PROG}: {text}", file=stderr)

    try:
        args = build_parser().parse_args(list(argv))
        config = load_configuration(args.params_file, args.profiles)
    except UsageError as exc:
        err(f"error: {exc}")
        err("usage: fsr {map,verify,sensitivity,threshold} [options]  (fsr --help)")
        return EXIT_USAGE
    except ConfigurationError as exc:
        err(f"invalid configuration: {exc.field}: {exc.reason}")
        return EXIT_USAGE
    made: list[Outputs] = []

    def outputs_for(names: Sequence[str]) -> Outputs:
        made.append(Outputs(Path(args.out), names, force=args.force))
        return made[-1]

    try:
        code = COMMANDS[args.command](args, config, outputs_for, stdout)
        written = [w for o in made for w in o.commit()]
    except UsageError as exc:
        err(f"error: {exc}")
        return EXIT_USAGE
    except OutputError as exc:
        err(str(exc))
        return EXIT_OUTPUT
    except OSError as exc:
        err(f"cannot write the outputs: {exc}")
        return EXIT_OUTPUT
    finally:
        for o in made:
            o.abort()            # after a commit this only closes what is closed already
    if not args.quiet:
        print("wrote " + ", ".join(written), file=stdout)
    return code


def _terminate(signum, frame) -> None:
    """SIGTERM behaves like Ctrl-C: nothing half-written is left behind."""
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point ``fsr``."""
    args = list(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return run(args)
    except KeyboardInterrupt:
        print(f"{_PROG}: interrupted; no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:  # a bug, not a user error: say so, with the traceback
        print(f"{_PROG}: internal error (please report it with the traceback below)",
              file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
