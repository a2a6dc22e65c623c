"""Command line: ``balloonjax simulate | sweep | sensitivity``. Errors are one line (``--debug``: traceback)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

EXIT_USAGE = 2


class CliError(Exception):
    """A user-facing error: printed as one line."""


def _positive(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a number") from None
        if not np.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a finite number > 0")
        return v

    return parse


def _finite(name, minimum=None):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a number") from None
        if not np.isfinite(v) or (minimum is not None and v < minimum):
            bound = "" if minimum is None else f" >= {minimum:g}"
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be a finite number{bound}")
        return v

    return parse


def _positive_int(name):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be an integer >= 1") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} = {text!r}: must be an integer >= 1")
        return v

    return parse


_segments = _positive_int("--segments")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (and exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="balloonjax", description="Tethered-balloon wind-scenario simulator.")
    ap.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="one wind scenario: time history CSV + Figure-10 style PNG")
    s.add_argument("--system", choices=["full", "scaled"], default="full", help="Table 4 (full) or Table 3 (scaled)")
    s.add_argument("--wind", type=_finite("--wind", 0.0), default=10.0, help="horizontal wind amplitude [m/s]")
    s.add_argument(
        "--updraft",
        type=_finite("--updraft"),
        default=0.0,
        help="vertical wind amplitude [m/s], > 0 updraft, < 0 downdraft",
    )
    s.add_argument("--start", type=_finite("--start", 0.0), default=10.0, help="ramp start time [s]")
    s.add_argument("--ramp", type=_positive("--ramp"), default=10.0, help="ramp duration [s]")
    s.add_argument("--duration", type=_positive("--duration"), default=300.0, help="simulated time [s]")
    s.add_argument("--dt", type=_positive("--dt"), default=None, help="RK4 step [s] (default: preset's)")
    s.add_argument("--output-dt", type=_positive("--output-dt"), default=0.1, help="history stride [s]")
    s.add_argument("--segments", type=_segments, default=None, help="cable segments (default: preset's)")
    s.add_argument("--out", type=Path, required=True, help="output directory")

    w = sub.add_parser("sweep", help="a wind-field grid from a sweep TOML file")
    w.add_argument("config", type=Path, help="sweep file (sweeps/*.toml)")
    w.add_argument("--out", type=Path, default=None, help="output directory (default: the file's [output].dir)")
    w.add_argument(
        "--chunk-size", type=int, default=None, help="scenarios per compiled call (default: from memory budget)"
    )
    w.add_argument("--overwrite", action="store_true", help="replace results of a different config in --out")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument(
        "--devices",
        type=_positive_int("--devices"),
        default=None,
        help="split each chunk over this many devices (default: all; on CPU one device per core)",
    )

    z = sub.add_parser("sensitivity", help="gradients of steady tension w.r.t. aero coefficients over winds")
    z.add_argument("config", type=Path, help="sensitivity file (sweeps/*.toml with a [sensitivity] table)")
    z.add_argument("--out", type=Path, default=None, help="output directory")
    return ap


def _cmd_simulate(args) -> int:
    from balloonjax.io import files as io, plots
    from balloonjax.solve import simulate as sm

    out = io.ensure_dir(args.out)
    hist = sm.scenario(
        args.system,
        wind_m_s=args.wind,
        vertical_m_s=args.updraft,
        start_s=args.start,
        ramp_s=args.ramp,
        duration_s=args.duration,
        n_segments=args.segments,
        dt_s=args.dt,
        output_dt_s=args.output_dt,
    )
    io.write_history_csv(out / "history.csv", hist)
    label = f"{args.system}: wind {args.wind:g} m/s, vertical {args.updraft:+g} m/s, ramp {args.ramp:g} s"
    plots.time_histories([(label, hist)], out / "history.png", title=label)
    summary = {k.removeprefix("summary_"): float(v) for k, v in hist.items() if k.startswith("summary_")}
    io.atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    status = "ok" if not np.isfinite(summary["first_nonfinite_s"]) else "nan"
    print(
        f"{label}: peak main-node tension {summary['max_main_tension_n']:.1f} N, peak offset "
        f"{summary['max_offset_m']:.1f} m, status {status} -> {out}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    args = parser.parse_args(argv)
    from balloonjax.solve.devices import use_cpu_cores

    use_cpu_cores(getattr(args, "devices", None))  # before JAX starts its backend
    from balloonjax.io.files import OutputError
    from balloonjax.model.params import ParameterError
    from balloonjax.solve.simulate import SimulationError

    user_errors = (CliError, ParameterError, SimulationError, OutputError)
    try:
        from balloonjax.io.config import ConfigError

        user_errors = user_errors + (ConfigError,)
    except ImportError:
        pass
    try:
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "sweep":
            from balloonjax.studies.sweep import cli_sweep

            return cli_sweep(args)
        if args.command == "sensitivity":
            from balloonjax.studies.sensitivity import cli_sensitivity

            return cli_sensitivity(args)
    except user_errors as e:
        if args.debug:
            raise
        print(f"balloonjax: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("balloonjax: interrupted", file=sys.stderr)
        return 130
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
