"""cdpr-plan: the command line, a thin layer over the library (pipeline.py).

    cdpr-plan part.gcode -c robot.yaml -o print.csv        plan a print (or an xyz path .csv)
    cat part.gcode | cdpr-plan - -c robot.yaml > print.csv the same, standard input to output
    cdpr-plan check print.csv -c robot.yaml                verify a written trajectory
    cdpr-plan check-config robot.yaml [part.gcode]         static workspace, does the part fit
    cdpr-plan plot part.gcode -c robot.yaml -o figs/       figures (needs the plot extra)
"""
from __future__ import annotations

import contextlib
import errno
import json
import multiprocessing as mp
import os
import signal
import sys
import traceback
from pathlib import Path

import click

from . import __version__
from .config import check_rate_hz, load_config
from .errors import CdprError, ConfigError, OutputError, printable, shown
from .output.atomic import (STDOUT_NAME, Outputs, defer_interrupt, remove_pending, temporary_dir,
                            write_error)

EXAMPLE = """\b
Examples (from the repository root: the bundled samples and the paper's robot):
  cdpr-plan samples/cura_part.gcode -c configs/laval-3dof.yaml -o part.csv
  cdpr-plan samples/paper_path.csv -c configs/laval-3dof.yaml -o traj.csv
  cdpr-plan samples/cura_part.gcode -c configs/laval-3dof.yaml -o part.mcap --rate 500 --report run.json
  cat samples/cura_part.gcode | cdpr-plan - -c configs/laval-3dof.yaml -q > part.csv
  cdpr-plan check part.csv -c configs/laval-3dof.yaml
  cdpr-plan check-config configs/laval-3dof.yaml samples/cura_part.gcode
"""
EXAMPLE_CHECK = """\b
Example:
  cdpr-plan check part.csv -c configs/laval-3dof.yaml --json report.json
"""
EXAMPLE_PREFLIGHT = """\b
Example:
  cdpr-plan check-config configs/laval-3dof.yaml samples/cura_part.gcode
"""
EXAMPLE_PLOT = """\b
Example:
  cdpr-plan plot samples/cura_part.gcode -c configs/laval-3dof.yaml -o figs/ --window 0 5
"""


class _DefaultGroup(click.Group):
    """``cdpr-plan FILE ...`` means ``cdpr-plan plan FILE ...``."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h", "--version"):
            args = ["plan"] + list(args)
        return super().parse_args(ctx, args)


def _fail(exc: BaseException, verbose: bool) -> None:
    if verbose:
        traceback.print_exc()
    code = exc.exit_code if isinstance(exc, CdprError) else 1
    if isinstance(exc, click.BadParameter):
        code = 2
    if isinstance(exc, OSError) and exc.errno == errno.EPIPE:
        # the report on standard output lost its reader (| head): an output error
        exc, code = write_error(exc, STDOUT_NAME), OutputError.exit_code
    _say(f"cdpr-plan: error: {exc}")
    sys.exit(code)


def _crash(exc: BaseException, verbose: bool) -> None:
    """An exception nobody raised on purpose: one line (exit 1), the traceback with -v."""
    if verbose:
        traceback.print_exc()
    hint = "" if verbose else " (run with -v for the traceback)"
    _say(f"cdpr-plan: error: internal error: {type(exc).__name__}: {exc}{hint}")
    sys.exit(1)


def _report(exc: Exception, verbose: bool) -> None:
    """Exit for what a command let through: a known error (CdprError, OSError) with its exit
    status, anything else as an internal error."""
    if isinstance(exc, (CdprError, OSError)):
        _fail(exc, verbose)
    else:
        _crash(exc, verbose)


def _say(message: str) -> None:
    """One line on stderr, safe for a terminal whatever the input held (see errors.printable)."""
    try:
        click.echo(printable(message), err=True)
    except (OSError, ValueError):       # stderr closed: the exit status says it
        pass


def _stderr_is_tty() -> bool:
    return _is_tty(sys.stderr)


def _stdout_is_tty() -> bool:
    return _is_tty(sys.stdout)


def _is_tty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _interrupt(signum, frame):
    """Ctrl-C, SIGTERM or SIGHUP (a closed terminal, a dropped ssh session): remove the
    outputs' temporary files, end the pool workers and exit 128 + the signal's number at
    once. Not a KeyboardInterrupt: one landing inside numba's compiler (a first run
    compiling its kernels) is swallowed by ctypes and breaks the compile, and one landing
    inside the pool's result handling can deadlock the pool's shutdown. It imports nothing
    (its modules are imported with the CLI's): a signal that lands inside an import leaves
    that module half made in sys.modules, and an import of it here would fail."""
    if defer_interrupt(signum):
        return
    remove_pending()
    for child in mp.active_children():
        child.terminate()
    _clear_line()
    _say(f"cdpr-plan: interrupted ({signal.Signals(signum).name}); no output written")
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    os._exit(128 + signum)


@contextlib.contextmanager
def _handling_signals():
    """The interrupt handler for the command's duration; the caller's handlers (a Python
    caller's, a test runner's) are given back on the way out. A signal the process was
    started ignoring stays ignored: SIGHUP under ``nohup``, SIGINT in a script's
    background job."""
    old = {sig: signal.signal(sig, _interrupt) for sig in _SIGNALS
           if signal.getsignal(sig) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


@click.group(cls=_DefaultGroup, context_settings={"help_option_names": ["-h", "--help"]},
             help="G-code to cable trajectories for cable-driven parallel robot printers.\n\n" + EXAMPLE)
@click.version_option(__version__, prog_name="cdpr-plan")
def main():
    pass


@main.command("plan", help="Plan a print (G-code) or an xyz path (.csv) and write the trajectory.\n\n" + EXAMPLE)
@click.argument("input", metavar="INPUT")
@click.option("-c", "--config", "config_path", required=True, type=click.Path(dir_okay=False),
              help="Robot config (YAML).")
@click.option("-o", "--output", default=None,
              help="Output file (.csv or .mcap), or '-' for CSV on stdout. Without -o: CSV on "
                   "stdout where it is a pipe or a file, refused on a terminal.")
@click.option("--format", "fmt", type=click.Choice(["csv", "mcap"]), default=None,
              help="Output format (default: from the output file's suffix).")
@click.option("--rate", "rate_hz", type=float, default=None, help="Controller rate in Hz (default: config).")
@click.option("--columns", default="", help="Extra CSV columns: speed,tension,feature,gcode_line,motor.")
@click.option("--overwrite", is_flag=True, help="Replace an existing output file.")
@click.option("--report", "report_path", default=None, help="Write the summary as JSON to this file.")
@click.option("-j", "--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("-q", "--quiet", is_flag=True, help="No summary or progress on stderr.")
@click.option("-v", "--verbose", is_flag=True, help="Tracebacks on errors.")
def plan_cmd(input, config_path, output, fmt, rate_hz, columns, overwrite, report_path, jobs,
             quiet, verbose):
    with _handling_signals():
        try:
            _plan(input, config_path, output, fmt, rate_hz, columns, overwrite, report_path,
                  jobs, quiet)
        except KeyboardInterrupt:
            _clear_line()
            _say("cdpr-plan: interrupted; no output written")
            sys.exit(130)
        except (CdprError, click.BadParameter, OSError) as exc:
            _clear_line()
            _fail(_located(exc, input, config_path), verbose)
        except Exception as exc:  # noqa: BLE001 - never a bare traceback
            _clear_line()
            _crash(exc, verbose)


def _plan(input, config_path, output, fmt, rate_hz, columns, overwrite, report_path, jobs, quiet):
    cfg = load_config(config_path)
    if rate_hz is not None:
        check_rate_hz(rate_hz, "--rate")
    if output is None:
        if _stdout_is_tty():
            # a row per sample: millions for a print, mixed with the progress on the terminal
            raise OutputError("standard output is a terminal: give an output file (-o print.csv "
                              "or -o print.mcap), or redirect it (> print.csv, | ...)")
        output = "-"
    fmt = fmt or ("mcap" if str(output).lower().endswith(".mcap") else "csv")
    if fmt == "mcap" and output == "-":
        raise OutputError("MCAP needs an output file (-o print.mcap)")
    extra = tuple(c.strip() for c in columns.split(",") if c.strip()) or cfg.output.columns
    # every output checked and opened (as a temporary file) before the work starts; all
    # of them appear at the end, or none
    with Outputs(overwrite=overwrite, inputs=(input, config_path)) as outs:
        fh = outs.add(output, binary=True)
        rf = outs.add(report_path, binary=False) if report_path else None
        # the planner (numba, half a second to import) once the config and the outputs
        # are known good: a refused config or output says so at once
        from . import pipeline
        from .frontend.encoding import InputLines
        # standard input is copied to a temporary file as it is read, the job's passes
        # then read that
        data = InputLines("-", "G-code") if input == "-" else None
        name = input if data is None else data.name
        n_jobs = _jobs(jobs, pipeline.default_jobs())
        # no bar between the rows of a trajectory written to the terminal (-o -)
        bar = _Progress(enabled=not quiet and _stderr_is_tty()
                        and not (output == "-" and _stdout_is_tty()), quiet=quiet)
        bar.status(f"reading {name} ...")
        with _compile_note(bar):
            # streamed: the G-code is read and made into paths a piece at a time, and
            # the paths split, planned, sampled, written and dropped a chunk at a time,
            # so memory does not grow with the print's length (the bar counts paths)
            job = pipeline.plan_file(name, cfg, rate_hz=rate_hz, jobs=n_jobs, data=data,
                                     progress=bar.planning, stream=True)
            blocks = bar.writing(pipeline.iter_samples(job), job)
            if fmt == "csv":
                from .output.csvfile import with_flex_columns, write_csv
                write_csv(fh, blocks, n_cables=cfg.n_cables,
                          columns=with_flex_columns(extra, cfg))
            else:
                from .output.mcap import write_mcap
                write_mcap(fh, blocks, n_cables=cfg.n_cables, anchors_m=cfg.anchors(),
                           rate_hz=job.rate_hz, metadata=pipeline.metadata(job))
        summ = pipeline.summary(job)
        if rf is not None:
            json.dump(summ, rf, indent=2, default=_json_default)
            rf.write("\n")
    if not quiet:
        click.echo("\n".join(printable(ln) for ln in format_summary(summ).split("\n")), err=True)


def _jobs(jobs: int | None, cores: int) -> int:
    """-j N: worker processes, at least 1 and at most 4 per core (each is a process)."""
    if jobs is None:
        return cores
    if not 1 <= jobs <= 4 * cores:
        raise click.BadParameter(f"-j must be between 1 and {4 * cores} (4 per core on "
                                 f"{cores} cores), got {jobs}")
    return jobs


def _located(exc: BaseException, input: str, config_path: str) -> BaseException:
    """A planning error from deep inside names the input (a config error the config); for
    a path file its ``line`` is a row (the planner keeps each point's row in the line
    column)."""
    if isinstance(exc, ConfigError):
        exc.located(file=str(config_path))
    if isinstance(exc, CdprError) and exc.file is None and not isinstance(exc, (OutputError, ConfigError)):
        if str(input).lower().endswith(".csv") and exc.line is not None and exc.row is None:
            exc.row, exc.line = exc.line, None
        exc.located(file="<stdin>" if input == "-" else str(input))
    return exc


def _json_default(o):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


_BAR = 30
_LINE = 79
_shown = [False]          # a progress line is on the terminal (cleared before any message)


def _clear_line():
    if _shown[0]:
        sys.stderr.write("\r" + " " * _LINE + "\r")
        sys.stderr.flush()
        _shown[0] = False


COMPILE_NOTE = ("compiling the planner's kernels: once after install or upgrade, "
                "a minute or two ...")


@contextlib.contextmanager
def _compile_note(bar):
    """While numba compiles a kernel (a first run: nothing cached yet), stderr says so, so
    the wait is not silent. Only this process says it: forked pool workers inherit the
    listener but not the terminal line."""
    from numba.core import event

    pid = os.getpid()

    class _Note(event.Listener):
        def on_start(self, ev):
            if os.getpid() == pid:
                bar.note(COMPILE_NOTE)

        def on_end(self, ev):
            pass

    note = _Note()
    event.register("numba:compile", note)
    try:
        yield
    finally:
        event.unregister("numba:compile", note)


class _Progress:
    """Progress on stderr, only when it is a terminal (and not with -q): a status line
    while reading and planning, then a bar while the samples are made and written
    (the sampling is lazy, so the bar follows both). Otherwise only a note, once, as a
    line of its own (unless quiet)."""

    def __init__(self, enabled: bool, quiet: bool = False):
        self.enabled = enabled
        self.quiet = quiet
        self.noted = False

    def _draw(self, text: str):
        if self.enabled:
            sys.stderr.write("\r" + text[:_LINE].ljust(_LINE))
            sys.stderr.flush()
            _shown[0] = True

    def status(self, text: str):
        self._draw(text)

    def note(self, text: str):
        """A status that a pipe or a log file sees too: a line on stderr, once."""
        if self.enabled:
            self._draw(text)
        elif not self.quiet and not self.noted:
            sys.stderr.write(f"cdpr-plan: {text}\n")
            sys.stderr.flush()
        self.noted = True

    def planning(self, done: int, total: int, n_subpaths: int):
        frac = done / total if total else 1.0
        self._draw(f"planning and writing [{'#' * int(frac * _BAR):<{_BAR}}] {done}/{total} "
                   f"paths, {n_subpaths} subpaths")

    def writing(self, blocks, job):
        """Pass the blocks through, drawing the bar."""
        if not self.enabled or job.streaming:
            # a streamed job's length is known only at its end: the planning bar goes on
            yield from blocks
            _clear_line()
            return
        total = max(1, int(round(job.duration_s * job.rate_hz)) + 1)
        done = 0
        self._draw(f"writing  [{'':<{_BAR}}]   0.0%")
        for blk in blocks:
            done += len(blk)
            frac = min(done / total, 1.0)
            self._draw(f"writing  [{'#' * int(frac * _BAR):<{_BAR}}] {100 * frac:5.1f}%  "
                       f"{done / job.rate_hz:.1f} of {job.duration_s:.1f} s")
            yield blk
        _clear_line()


def format_summary(s: dict) -> str:
    src = "row" if str(s["input"]).lower().endswith(".csv") else "G-code line"
    by = ", ".join(f"{k} {v:.3f} m" for k, v in s["path_length_by_feature_m"].items() if v > 0)
    act = ", ".join(f"{k} {v:.3f} m" for k, v in list(s["active_limits_m"].items())[:6]) or "none"
    lines = [
        f"cdpr-plan {s['version']}: {s['input']}",
        f"  print time      {_hms(s['duration_s'])} ({s['samples']} samples at {s['rate_hz']:g} Hz,"
        f" dwells {s['dwell_s']:.3f} s)",
        f"  path length     {s['path_length_m']:.3f} m ({by or 'none'})",
        f"  paths           {s['paths']} in {s['subpaths']} subpaths; {s['events']} events",
        f"  peak speed      {s['peak_speed_mps']:.4f} m/s{_where(s['peak_speed_at'], 1, src)}",
        f"  peak tension    {s['peak_tension_n']:.3f} N{_cable(s['peak_tension_at'])}"
        f"{_where(s['peak_tension_at'], 2, src)}",
        f"  least tension   {_n(s['min_tension_n'])} N{_cable(s['min_tension_at'])}"
        f"{_where(s['min_tension_at'], 2, src)}",
        *([f"  flex correction {s['flex_correction_max_mm']:.3f} mm{_cable(s['flex_correction_at'])}"
           f"{_where(s['flex_correction_at'], 2, src)}"] if s.get("flex_correction_max_mm") is not None else []),
        f"  active limits   {act} (path length where each binds)",
        f"  fill smoothing  max deviation {s['smoothing_deviation_mm']:.4f} mm",
        f"  planning        {s['front_end_time_s']:.2f} s front end, PATHSPLIT + MTTS {s['plan_cpu_s']:.2f} s CPU "
        f"(the writer waited {s['plan_time_s']:.2f} s for it)",
    ]
    if s.get("jerk_excess_samples"):
        lines.append(f"  jerk            {s['jerk_excess_samples']} sample(s) read above the limit "
                     "(no slower law read within it)")
    if s["warnings"]:
        lines.append(f"  warnings        {s['warnings']} (first: {s['warning_lines'][0]})")
    else:
        lines.append("  warnings        0")
    return "\n".join(lines)


def _n(v):
    return "n/a" if v is None else f"{v:.3f}"


def _hms(sec: float) -> str:
    """``3349.625 s (55 min 49.6 s)``: seconds, and minutes / hours when long."""
    if sec < 60:
        return f"{sec:.3f} s"
    h, rest = divmod(sec, 3600)
    m, r = divmod(rest, 60)
    long = f"{int(h)} h {int(m)} min {r:.0f} s" if h else f"{int(m)} min {r:.1f} s"
    return f"{sec:.3f} s ({long})"


def _cable(at) -> str:
    return f" in cable {at[1]}" if at and len(at) > 2 else ""


def _where(at, pos_index: int, src: str = "G-code line") -> str:
    """`` at t = 1.234 s, (x, y, z) m, G-code line 56`` from a summary ``*_at`` tuple
    (t, [cable,] position, gcode_line); ``src`` names the line ("row" for a path file)."""
    if not at:
        return ""
    out = f" at t = {at[0]:.3f} s"
    if len(at) > pos_index:
        out += ", (" + ", ".join(f"{c:.4f}" for c in at[pos_index]) + ") m"
    if len(at) > pos_index + 1 and at[pos_index + 1]:
        out += f", {src} {at[pos_index + 1]}"
    return out


@main.command("check", help="Verify a written trajectory (CSV or MCAP) against the config's limits, "
                            "independently of the planner. Exit status 1 if any limit is exceeded, "
                            "3 if the file is malformed.\n\n" + EXAMPLE_CHECK)
@click.argument("trajectory", type=click.Path(exists=True, dir_okay=False))
@click.option("-c", "--config", "config_path", required=True, type=click.Path(dir_okay=False))
@click.option("--json", "json_out", default=None, help="Also write the report as JSON ('-' = stdout).")
@click.option("--overwrite", is_flag=True, help="Replace an existing JSON report.")
@click.option("-v", "--verbose", is_flag=True)
def check_cmd(trajectory, config_path, json_out, overwrite, verbose):
    from .check.checker import check_main
    with _handling_signals():
        try:
            cfg = load_config(config_path)
            with Outputs(overwrite=overwrite, inputs=(trajectory, config_path)) as outs:
                # the checker writes its report to the path given: a temporary file here,
                # which Outputs reserved (and so already exists) and renames at the end
                target = outs.reserve(json_out) if json_out is not None else None
                try:
                    code = check_main(trajectory, cfg, json_out=target, overwrite=True)
                except OSError as exc:
                    full = exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
                    if target is None or target == "-" or not (full or exc.filename == target):
                        raise
                    raise OutputError(f"cannot write output: {exc.strerror}", file=json_out) from None
            sys.exit(code)
        except Exception as exc:  # noqa: BLE001 - never a bare traceback
            _report(exc, verbose)


@main.command("check-config", help="Pre-flight: the static workspace at the bed's height and, with a "
                                   "G-code file ('-' = standard input), whether the part fits, with "
                                   "how much room or how far off. Exit status 0 if it fits, 1 if "
                                   "not.\n\n" + EXAMPLE_PREFLIGHT)
@click.argument("config_path", type=click.Path(exists=True, dir_okay=False))
@click.argument("gcode", required=False, type=click.Path(exists=True, dir_okay=False, allow_dash=True))
@click.option("-v", "--verbose", is_flag=True)
def check_config_cmd(config_path, gcode, verbose):
    with _handling_signals():
        try:
            from .preflight import preflight_main
            cfg = load_config(config_path)
            sys.exit(preflight_main(cfg, gcode))
        except ConfigError as exc:
            _report(exc.located(file=str(config_path)), verbose)
        except Exception as exc:  # noqa: BLE001 - never a bare traceback
            _report(exc, verbose)


def _subpath_list(ctx, param, value: str) -> list[int]:
    try:
        idx = [int(x) for x in value.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"must be subpath numbers like 0,1, got {shown(value)}") from None
    if any(i < 0 for i in idx):
        raise click.BadParameter(f"subpath numbers start at 0, got {shown(value)}")
    return idx


@main.command("import-config", help="Write a robot config (YAML, to standard output) from a "
                                    "RepRapFirmware Hangprinter config.g (M669 anchors, M666 spools, "
                                    "buildup, line stiffness, forces and mass, M201/M203 limits), naming in comments every "
                                    "setting used and ignored.")
@click.argument("config_g", type=click.Path(exists=True, dir_okay=False))
@click.option("-v", "--verbose", is_flag=True)
def import_config_cmd(config_g, verbose):
    try:
        from .rrf_import import import_rrf
        click.echo(import_rrf(Path(config_g).read_text(), config_g), nl=False)
    except Exception as exc:  # noqa: BLE001 - never a bare traceback
        _report(exc, verbose)


@main.command("plot", help="Write PNG figures: MTTS stages per subpath, kinematics and tensions "
                           "against time with limits, the path in 3D and plan view. Needs the "
                           "'plot' extra (matplotlib).\n\n" + EXAMPLE_PLOT)
@click.argument("input")
@click.option("-c", "--config", "config_path", required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--outdir", default="plots", show_default=True)
@click.option("--window", nargs=2, type=float, default=None, help="Time window START END (s).")
@click.option("--subpaths", default="0", show_default=True, callback=_subpath_list,
              help="Subpaths for the stage figure, e.g. 0,1.")
@click.option("--overwrite", is_flag=True, help="Replace existing figures.")
@click.option("-v", "--verbose", is_flag=True)
def plot_cmd(input, config_path, outdir, window, subpaths, overwrite, verbose):
    with _handling_signals():
        try:
            for path in _plot(input, config_path, outdir, window, subpaths, overwrite):
                click.echo(path)
        except ImportError as exc:
            _say(f"cdpr-plan: error: plotting needs matplotlib: pip install 'cdpr-plan[plot]' ({exc})")
            sys.exit(1)
        except ConfigError as exc:
            _report(exc.located(file=str(config_path)), verbose)
        except Exception as exc:  # noqa: BLE001 - never a bare traceback
            _report(exc, verbose)


def _plot(input, config_path, outdir, window, subpaths, overwrite) -> list[str]:
    """The figures are drawn into a temporary directory, then written into ``outdir`` by
    the same rules as every output (all of them or none, no file read or clobbered);
    in an existing ``outdir`` the files are checked before anything is planned."""
    from .plots.figures import figure_names, plot_main
    cfg = load_config(config_path)
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise OutputError("is not a directory", file=str(out))
    dests = [out / f for f in figure_names(input)]
    with temporary_dir() as tmp, Outputs(overwrite=overwrite, inputs=(input, config_path)) as outs:
        streams = [outs.add(d, binary=True) for d in dests] if out.is_dir() else None
        drawn = plot_main(input, cfg, tmp, window=window, subpaths=subpaths)
        if streams is None:
            try:
                out.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot create the directory: {exc.strerror}",
                                  file=str(out)) from None
            streams = [outs.add(d, binary=True) for d in dests]
        for stream, f in zip(streams, drawn, strict=True):
            stream.write(Path(f).read_bytes())
    return [str(d) for d in dests]


if __name__ == "__main__":  # pragma: no cover
    main()
