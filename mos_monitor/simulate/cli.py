"""``simulate``: make trial bags from the command line.

::

    simulate small_backward -o out/sb --seed 7
    simulate large_backward -o out/lb10 --repeat 10 --force
    simulate large_backward -o out/fast --platform-rate 1000 --platform-phase 0.37
    simulate --sample-bags bags/ --force        # regenerate the shipped sample bags
    simulate --list
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Optional, Sequence

from .bag import write_sample_bags, write_trial_bag
from .defaults import (
    ARRIVAL_JITTER_S, DEFAULT_HEIGHT, DEFAULT_MASS, default_profiles_path, DEFAULT_RATE_HZ,
    DEFAULT_TAIL_S, SAMPLE_BAGS, TORQUE_MODELS, VELOCITY_FILTERS,
)
from .trial import perturbed_axes, simulate_session
from ..model import AXES, ConfigurationError, load_profiles, Subject


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):

    def error(self, message: str) -> None:  # never exit from inside parse_args
        raise _UsageError(message)


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="simulate",
        description="Simulate platform-perturbation trials (nonlinear inverted pendulum with a "
                    "delayed ankle controller that steps when it cannot recover) and write them "
                    "as rosbag2 MCAP bags with /com, /platform, /trial_start and /sim/step.",
        epilog="examples:\n"
               "  simulate small_backward -o out/sb --seed 7\n"
               "  simulate large_backward -o out/lb10 --repeat 10\n"
               "  simulate --sample-bags bags/ --force   (regenerate the shipped sample bags)\n"
               "  simulate --list",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("profile", nargs="?", metavar="PROFILE",
                   help="name of a profile in the profiles file (see --list)")
    p.add_argument("-o", "--output", metavar="OUTDIR", help="bag directory to create")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="replace existing output")
    p.add_argument("--profiles", metavar="FILE",
                   help="perturbation profiles file (default config/perturbations.yaml)")
    p.add_argument("--axis", choices=AXES,
                   help="axis to perturb (default: the axes the profile moves)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="N trials back to back, each with its own trigger (default 1)")
    p.add_argument("--duration", type=float, metavar="S",
                   help=f"recording after each trigger, s (default: profile end + "
                        f"{DEFAULT_TAIL_S:g} s)")
    p.add_argument("--height", type=float, default=DEFAULT_HEIGHT,
                   help=f"body height, m (default {DEFAULT_HEIGHT})")
    p.add_argument("--mass", type=float, default=DEFAULT_MASS,
                   help=f"body mass, kg (default {DEFAULT_MASS})")
    p.add_argument("--torque-model", choices=TORQUE_MODELS, default="shear",
                   help="CoP-torque relation of the simulated body (default shear)")
    p.add_argument("--velocity-filter", choices=VELOCITY_FILTERS, default="causal",
                   help="CoM velocity filter of the simulated mocap pipeline (default causal)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"motion-capture rate, a divisor of 1000 (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--platform-rate", type=float, metavar="HZ",
                   help="rate of the /platform stream (default: the mocap's, same ticks)")
    p.add_argument("--platform-phase", type=float, default=0.0, metavar="MS",
                   help="offset of the platform's ticks from the mocap's, ms (default 0)")
    p.add_argument("--arrival-jitter", type=float, default=ARRIVAL_JITTER_S * 1e3, metavar="MS",
                   help="each CoM and platform message is logged up to this long after its "
                        f"stamp, ms (default {ARRIVAL_JITTER_S * 1e3:g}: the order of an "
                        "instant's two messages varies)")
    p.add_argument("--no-compression", action="store_true",
                   help="write uncompressed MCAP chunks (default: zstd)")
    p.add_argument("--sample-bags", metavar="DIR",
                   help="regenerate the shipped sample bags "
                        f"({', '.join(SAMPLE_BAGS)}) into DIR")
    p.add_argument("--list", action="store_true", help="list the profiles and exit")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return p


def describe(trial) -> str:
    """One line of what was simulated: profile, samples, and the simulated truth of a step."""
    step = (f"steps at {trial.step_onset_s:.2f} s ({trial.step_axis}, foot-off)"
            if trial.stepped else "no step")
    return (f"{trial.profile_name}, seed {trial.seed}, {trial.n} samples at "
            f"{trial.rate_hz:g} Hz, {step}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console script ``simulate``; returns the exit code (2 for usage errors)."""
    from ..io.bagwrite import BagWriteError, OutputExistsError

    parser = _build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        modes = sum([args.profile is not None, args.sample_bags is not None, args.list])
        if modes != 1:
            raise _UsageError("give exactly one of PROFILE, --sample-bags DIR or --list")
        if args.profile is not None and not args.output:
            raise _UsageError("PROFILE needs an output bag directory: -o OUTDIR")
        if args.sample_bags is not None and (
                args.output or args.repeat != 1 or args.axis or args.duration is not None
                or args.platform_rate is not None or args.platform_phase
                or args.rate != DEFAULT_RATE_HZ):
            raise _UsageError("--sample-bags takes only a directory (and --force, --profiles); "
                              "the sample bags have fixed settings")
        if args.seed < 0:
            raise _UsageError(f"--seed must be >= 0, got {args.seed}")
        if args.repeat < 1:
            raise _UsageError(f"--repeat must be >= 1, got {args.repeat}")
        profiles = load_profiles(args.profiles or default_profiles_path())

        if args.list:
            for name, prof in profiles.items():
                axes = ",".join(perturbed_axes(prof))
                print(f"{name:<16} {axes:<9} {prof.description}")
            return 0

        if args.sample_bags is not None:
            trials = write_sample_bags(args.sample_bags, force=args.force, profiles=profiles)
            if not args.quiet:
                for name, trial in trials.items():
                    print(f"wrote {Path(args.sample_bags) / name}: {describe(trial)}")
            return 0

        if args.profile not in profiles:
            raise ConfigurationError(
                "profile", f"unknown profile {args.profile!r}; known profiles: "
                f"{', '.join(profiles)}")
        out = Path(args.output)
        if (out.exists() or out.is_symlink()) and not args.force:
            raise OutputExistsError(out)
        subject = Subject.from_measurements(args.height, args.mass)
        trials = simulate_session(
            args.profile, repeat=args.repeat, seed=args.seed, profiles=profiles,
            subject=subject, axis=args.axis, duration=args.duration,
            torque_model=args.torque_model, velocity_filter=args.velocity_filter,
            rate_hz=args.rate, platform_rate_hz=args.platform_rate,
            platform_phase=args.platform_phase * 1e-3, arrival_jitter=args.arrival_jitter * 1e-3)
        if trials[0].trigger_frame_id == "" and not args.quiet:
            print(f"note: profile {args.profile} was moved to the {args.axis} axis; "
                  "/trial_start carries an empty frame_id (arm the profile yourself)",
                  file=sys.stderr)
        write_trial_bag(trials, out, force=args.force,
                        compression=None if args.no_compression else "zstd")
        if not args.quiet:
            print(f"wrote {out} ({len(trials)} trial{'s' if len(trials) > 1 else ''}):")
            for k, trial in enumerate(trials, 1):
                print(f"  trial {k}: {describe(trial)}")
            print(f"margins and the Table-4 summary: replay {out}")
        return 0
    except _UsageError as exc:
        parser.print_usage(sys.stderr)
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    except OutputExistsError as exc:
        print(f"simulate: error: {exc.path} exists already; pass --force to replace it",
              file=sys.stderr)
        return 2
    except ConfigurationError as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    except (BagWriteError, OSError) as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
