"""The first run after install: numba compile time, where it goes, and the warm run.

    python benchmarks/bench_coldstart.py                  # README command cold + warm, kernels
    python benchmarks/bench_coldstart.py --jobs 1 0       # also the cold run at -j 1
    python benchmarks/bench_coldstart.py --pytest         # also the test suite, cold cache
    python benchmarks/bench_coldstart.py --skip-readme    # only the per-kernel breakdown
    python benchmarks/bench_coldstart.py --wheel          # also the first run after pip install

Every cold figure is a fresh process with ``NUMBA_CACHE_DIR`` pointing to a new, empty
temporary directory (deleted at the end), so nothing compiled earlier is loaded:

1. The README's first command, ``cdpr-plan samples/cura_part.gcode -c
   configs/laval-3dof.yaml -o part.csv`` (run as ``python -m cdpr_slice2traj.cli``, output in
   the temporary directory), once per ``--jobs`` value (0 = the CLI's default, all cores),
   each with its own empty cache: wall time of the cold run, then of a second (warm) run
   on the same cache, and what the cold run printed on stderr before its summary.
2. Per kernel: a fresh process with an empty cache installs a listener on numba's
   ``numba:compile`` event (numba.core.event; fired for a real compile only, not a cache
   load) before importing the package, then runs in-process, in order: ``import
   cdpr_slice2traj.cli`` (kernels with explicit signatures compile at import), ``plan``
   of the README's command at -j 1 (so every compile happens in this process), ``check``
   of its CSV, ``check-config`` with the G-code, ``plot`` (if matplotlib is there), and
   last an import of every module of the package. A compile of a callee happens inside
   its caller's (typing the call compiles it), so each compile's own time is its span
   minus the nested compiles in it. Printed: the phases (wall, compile time, functions and
   signatures compiled), the top 25 functions by own compile time with their signatures,
   the functions compiled for several signatures (and for which argument types), the
   jitted functions never compiled on their own (``inline="always"`` ones are inlined
   into each caller's IR and compiled there again; the others no command here calls), and
   the share of compile time the ``plan`` command needs against what only
   check / check-config / plot need.
3. With ``--pytest``: ``python -m pytest -q -p no:cacheprovider -n 0 [--pytest-args ...]`` with
   an empty cache and the same listener in a plugin: wall time, compile time (in the test
   process; compiles in pool workers forked by a test are not seen, so this is a lower
   bound), and the slowest tests with their compile share.
4. With ``--wheel``: the first run after installing a wheel. ``pip wheel --no-deps
   --no-build-isolation`` of this checkout (its setup.py compiles the kernels into the
   wheel: that time is what the install adds), ``pip install --no-deps --target`` into a
   new directory, then the README command with only that directory on ``PYTHONPATH`` and
   ``NUMBA_CACHE_DIR`` unset, so that it loads what the wheel holds: wall time, peak RSS,
   whether it noted a compile, and the cache files it added. Needs setuptools and wheel (the
   ``bench`` extra).

The machine may be shared: the load average is printed; compile time scales with it.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_prints import child_env, load_average, run_measured

REPO = Path(__file__).resolve().parents[1]
README_ARGS = ["samples/cura_part.gcode", "-c", "configs/laval-3dof.yaml"]

# The listener, shared by the kernel profile (below) and the pytest plugin: records each
# real compile (function, module, argument types, start, own and total seconds).
_LISTENER = r'''
import time
import numba.core.event as _ev


class CompileRecorder(_ev.Listener):
    def __init__(self):
        self.records, self._stack, self.phase = [], [], ""

    def on_start(self, event):
        self._stack.append([time.perf_counter(), 0.0])

    def on_end(self, event):
        t0, nested = self._stack.pop()
        total = time.perf_counter() - t0
        if self._stack:
            self._stack[-1][1] += total
        d = event.data["dispatcher"]
        self.records.append({
            "name": d.py_func.__qualname__, "module": d.py_func.__module__,
            "args": [str(a) for a in event.data["args"]],
            "phase": self.phase, "depth": len(self._stack), "total_s": total,
            "own_s": total - nested,
            "inline": d.targetoptions.get("inline", "never")})

    def top_level_s(self):
        return sum(r["total_s"] for r in self.records if r["depth"] == 0)


def install():
    rec = CompileRecorder()
    _ev.register("numba:compile", rec)
    return rec
'''

_PROFILE = r'''
import importlib, json, os, pkgutil, sys, time
sys.path.insert(0, os.environ["BENCH_COLDSTART_DIR"])
from _compile_listener import install
rec = install()
out_dir = sys.argv[1]
phases = []


def phase(name, fn):
    rec.phase = name
    n0, t0, c0 = len(rec.records), time.perf_counter(), time.process_time()
    err = ""
    try:
        fn()
    except SystemExit as exc:
        err = "" if not exc.code else f"exit {exc.code}"
    except Exception as exc:
        err = f"{type(exc).__name__}: {exc}"
    new = rec.records[n0:]
    phases.append({"phase": name, "wall_s": time.perf_counter() - t0, "error": err,
                   "cpu_s": time.process_time() - c0,
                   "compile_s": sum(r["total_s"] for r in new if r["depth"] == 0),
                   "functions": len({(r["module"], r["name"]) for r in new}),
                   "signatures": len(new)})


def cli(*args):
    from cdpr_slice2traj import cli as c
    c.main(list(args), prog_name="cdpr-plan", standalone_mode=False)


csv = os.path.join(out_dir, "part.csv")
readme = sys.argv[2:5]
phase("import cli", lambda: importlib.import_module("cdpr_slice2traj.cli"))
phase("plan -j 1", lambda: cli(*readme, "-o", csv, "-j", "1", "-q"))
phase("check", lambda: cli("check", csv, *readme[1:]))
phase("check-config", lambda: cli("check-config", readme[2], readme[0]))
try:
    import matplotlib
    matplotlib.use("Agg")
    phase("plot", lambda: cli("plot", *readme, "-o", os.path.join(out_dir, "figs"),
                              "--window", "0", "5"))
except ImportError:
    pass


def import_all():
    import cdpr_slice2traj
    for m in pkgutil.walk_packages(cdpr_slice2traj.__path__, "cdpr_slice2traj."):
        importlib.import_module(m.name)


phase("import all modules", import_all)
from numba.core.registry import CPUDispatcher
jitted = []
for name, mod in sorted(sys.modules.items()):
    if not name.startswith("cdpr_slice2traj"):
        continue
    for attr, obj in vars(mod).items():
        if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
            jitted.append({"module": name, "name": obj.py_func.__qualname__,
                           "inline": obj.targetoptions.get("inline", "never"),
                           "eager": not obj._can_compile,
                           "signatures": len(obj.signatures)})
json.dump({"records": rec.records, "phases": phases, "jitted": jitted},
          open(os.path.join(out_dir, "profile.json"), "w"))
'''

_PLUGIN = r'''
import json, os, sys, time
import pytest
sys.path.insert(0, os.environ["BENCH_COLDSTART_DIR"])
from _compile_listener import install

_rec = install()
_t0 = time.perf_counter()
_tests = {}


def pytest_collection_finish(session):
    _tests["<collection and imports>"] = {"compile_s": _rec.top_level_s(), "wall_s": time.perf_counter() - _t0}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    n0, t0 = len(_rec.records), time.perf_counter()
    yield
    new = _rec.records[n0:]
    _tests[item.nodeid] = {"wall_s": time.perf_counter() - t0,
                           "compile_s": sum(r["total_s"] for r in new if r["depth"] == 0)}


def pytest_sessionfinish(session, exitstatus):
    with open(os.environ["BENCH_COLDSTART_OUT"], "w") as fh:
        json.dump({"wall_s": time.perf_counter() - _t0, "compile_s": _rec.top_level_s(),
                   "exit": int(exitstatus), "tests": _tests}, fh)
'''


def env_with(cache_dir: Path, **extra) -> dict:
    env = child_env()
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env.update(extra)
    return env


def timed(argv, env, timeout) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    res = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    return time.perf_counter() - t0, res


def readme_runs(work: Path, jobs: int, timeout: float) -> None:
    cache = Path(tempfile.mkdtemp(prefix="numba_cache_", dir=work))
    out = work / "part.csv"
    argv = [sys.executable, "-m", "cdpr_slice2traj.cli", *README_ARGS, "-o", str(out), "--overwrite"]
    if jobs:
        argv += ["-j", str(jobs)]
    label = f"-j {jobs}" if jobs else "default -j"
    cold, res = timed(argv, env_with(cache), timeout)
    if res.returncode:
        print(f"README command ({label}) exited {res.returncode}:\n{res.stderr[-2000:]}")
        return
    warm, res2 = timed(argv, env_with(cache), timeout)
    n_cache = sum(1 for p in cache.rglob("*") if p.is_file())
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    print(f"README command, {label}: cold (empty cache) {cold:.1f} s, warm (second run) "
          f"{warm:.1f} s; {n_cache} cache files written; load {load_average()}")
    print(f"  the cold run's stderr ({len(lines)} lines) starts: "
          f"{lines[0][:100] if lines else '(nothing)'!r}")
    out.unlink(missing_ok=True)


def wheel_run(work: Path, timeout: float) -> None:
    from cdpr_slice2traj.cli import COMPILE_NOTE

    wheels, site = work / "wheel", work / "site"
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    build_s, res = timed([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels),
                          str(REPO)], child_env(), timeout)
    if res.returncode:
        print(f"pip wheel exited {res.returncode}:\n{res.stderr[-2000:]}")
        return
    wheel = next(wheels.glob("*.whl"))
    _, res = timed([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], child_env(), timeout)
    if res.returncode:
        print(f"pip install exited {res.returncode}:\n{res.stderr[-2000:]}")
        return
    shipped = sum(1 for _ in site.rglob("*.nbi"))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(site)
    argv = [sys.executable, "-m", "cdpr_slice2traj.cli", *README_ARGS, "-o", str(work / "part.csv")]
    first = run_measured(argv, env=env, cwd=REPO, timeout=timeout)
    added = sum(1 for _ in site.rglob("*.nbi")) - shipped
    print(f"after install: building the wheel (with its kernels) {build_s:.1f} s, "
          f"{wheel.stat().st_size / 2**20:.1f} MiB, {shipped} cached kernels; the README command "
          f"then {first['wall_s']:.1f} s, peak RSS {first['maxrss_mib']:.0f} MiB (exit {first['code']}), "
          f"{'noted a compile' if COMPILE_NOTE in first['stderr'] else 'compiled nothing (no note)'}, "
          f"{added} kernels added to the cache; load {load_average()}")


def _differences(sigs: list) -> str:
    """The argument positions where a function's signatures differ, and the types there."""
    if len({len(s) for s in sigs}) > 1:
        return "different argument counts: " + " | ".join(f"({len(s)} args)" for s in sigs)
    out = []
    for i, types in enumerate(zip(*sigs)):
        if len(set(types)) > 1:
            out.append(f"arg {i}: " + " | ".join(t[:40] for t in types))
    return "; ".join(out) if out else "identical argument types (separate dispatchers or closures)"


def kernel_profile(work: Path, timeout: float, top: int) -> None:
    cache = Path(tempfile.mkdtemp(prefix="numba_cache_", dir=work))
    out_dir = Path(tempfile.mkdtemp(prefix="profile_", dir=work))
    wall, res = timed([sys.executable, "-c", _PROFILE, str(out_dir), *README_ARGS],
                      env_with(cache, BENCH_COLDSTART_DIR=str(work)), timeout)
    if res.returncode or not (out_dir / "profile.json").is_file():
        print(f"kernel profile failed (exit {res.returncode}):\n{res.stderr[-3000:]}")
        return
    prof = json.loads((out_dir / "profile.json").read_text())
    recs, phases, jitted = prof["records"], prof["phases"], prof["jitted"]
    print(f"\nper-kernel compile profile: one fresh process, empty cache, {wall:.1f} s in all; "
          f"load {load_average()}")
    print(f"{'phase':<20} {'wall s':>7} {'CPU s':>6} {'compile s':>9} {'functions':>9} "
          f"{'signatures':>10}  note")
    for p in phases:
        print(f"{p['phase']:<20} {p['wall_s']:>7.1f} {p['cpu_s']:>6.1f} {p['compile_s']:>9.1f} "
              f"{p['functions']:>9} {p['signatures']:>10}  {p['error']}")
    print("(compile s = wall time inside numba's compiles; CPU s = this process's CPU time: "
          "the compiler is single-threaded, so CPU s is the figure a quiet machine would show)")

    by_fn: dict = {}
    for r in recs:
        f = by_fn.setdefault((r["module"], r["name"]), {"own_s": 0.0, "sigs": [], "phase": r["phase"],
                                                        "inline": r["inline"]})
        f["own_s"] += r["own_s"]
        f["sigs"].append(r["args"])
    total = sum(f["own_s"] for f in by_fn.values())
    n_sigs = sum(len(f["sigs"]) for f in by_fn.values())
    print(f"\n{len(by_fn)} functions compiled, {n_sigs} signatures, {total:.1f} s of compiling "
          f"(own time, summed). Top {top} by own compile time:")
    print(f"{'own s':>6} {'share':>6} {'sigs':>4}  {'function':<52} first needed by")
    ranked = sorted(by_fn.items(), key=lambda kv: -kv[1]["own_s"])
    for (mod, name), f in ranked[:top]:
        short = mod.replace("cdpr_slice2traj.", "")
        print(f"{f['own_s']:>6.2f} {f['own_s'] / total * 100:>5.1f}% {len(f['sigs']):>4}  "
              f"{(short + '.' + name)[:52]:<52} {f['phase']}")

    multi = [(k, f) for k, f in ranked if len(f["sigs"]) > 1]
    print(f"\n{len(multi)} functions compiled for more than one signature "
          f"({sum(len(f['sigs']) - 1 for _, f in multi)} extra compiles, "
          f"{sum(f['own_s'] * (1 - 1 / len(f['sigs'])) for _, f in multi):.1f} s at their mean cost):")
    ours = [(k, f) for k, f in multi if not k[0].startswith("numba.")]
    theirs = [(k, f) for k, f in multi if k[0].startswith("numba.")]
    for (mod, name), f in ours[:20]:
        print(f"  {mod.replace('cdpr_slice2traj.', '')}.{name}: {len(f['sigs'])} signatures, "
              f"{f['own_s']:.1f} s; {_differences(f['sigs'])}")
    if theirs:
        print(f"  and numba's own overloads (np.empty, np.zeros, searchsorted, typed lists ...): "
              f"{len(theirs)} functions, {sum(len(f['sigs']) for _, f in theirs)} signatures, "
              f"{sum(f['own_s'] for _, f in theirs):.1f} s")

    compiled = set(by_fn)
    never = [j for j in jitted if (j["module"], j["name"]) not in compiled]
    inl = [j for j in never if j["inline"] == "always"]
    other = [j for j in never if j["inline"] != "always"]
    eager = [j for j in jitted if j["eager"]]
    print(f"\n{len(jitted)} jitted functions in the package: {len(compiled & {(j['module'], j['name']) for j in jitted})} "
          f"compiled above; {len(inl)} inline='always' (inlined into each caller's IR, never "
          f"compiled on their own); {len(other)} not called by these commands"
          f"{': ' + ', '.join(j['module'].replace('cdpr_slice2traj.', '') + '.' + j['name'] for j in other[:12]) if other else ''}"
          f"{' ...' if len(other) > 12 else ''}; {len(eager)} with explicit signatures "
          f"(compiled at import)")

    plan_phases = {"import cli", "plan -j 1"}
    plan_s = sum(r["own_s"] for r in recs if r["phase"] in plan_phases)
    plan_n = sum(1 for f in by_fn.values() if f["phase"] in plan_phases)
    rest = {}
    for r in recs:
        if r["phase"] not in plan_phases:
            e = rest.setdefault(r["phase"], [0, 0.0, 0])
            e[0] += 1
            e[1] += r["own_s"]
            e[2] += by_fn[r["module"], r["name"]]["phase"] == r["phase"]
    print(f"the plan command (import + plan) compiles {plan_n} functions, {plan_s:.1f} s "
          f"({plan_s / total * 100:.0f} % of all compiling); compiled later, for the other "
          f"commands only: " + "; ".join(f"{ph} {n} signatures ({new} new functions) {s:.1f} s"
                                         for ph, (n, s, new) in rest.items()))


def pytest_cold(work: Path, timeout: float, extra: list) -> None:
    cache = Path(tempfile.mkdtemp(prefix="numba_cache_", dir=work))
    (work / "_coldstart_plugin.py").write_text(_PLUGIN)
    out = work / "pytest.json"
    env = env_with(cache, BENCH_COLDSTART_DIR=str(work), BENCH_COLDSTART_OUT=str(out))
    env["PYTHONPATH"] += os.pathsep + str(work)
    wall, res = timed([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0",
                       "-p", "_coldstart_plugin", *extra], env, timeout)
    if not out.is_file():
        print(f"pytest run failed (exit {res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
        return
    r = json.loads(out.read_text())
    tail = [ln for ln in res.stdout.splitlines()
            if any(w in ln for w in (" passed", " failed", " error", " skipped"))][-1:]
    print(f"\npython -m pytest, empty cache: {wall:.1f} s wall (exit {r['exit']}: "
          f"{tail[0] if tail else ''}); compiling in the test process {r['compile_s']:.1f} s "
          f"({r['compile_s'] / wall * 100:.0f} %), the rest {wall - r['compile_s']:.1f} s; "
          f"load {load_average()}")
    tests = sorted(r["tests"].items(), key=lambda kv: -kv[1]["wall_s"])
    print(f"{'wall s':>7} {'compile s':>9}  test (slowest 25)")
    for name, t in tests[:25]:
        print(f"{t['wall_s']:>7.1f} {t['compile_s']:>9.1f}  {name[:100]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, nargs="+", default=[0],
                    help="-j of the README runs (0 = the CLI's default)")
    ap.add_argument("--skip-readme", action="store_true", help="no README command runs")
    ap.add_argument("--skip-kernels", action="store_true", help="no per-kernel profile")
    ap.add_argument("--pytest", action="store_true", help="also the test suite, cold cache")
    ap.add_argument("--pytest-args", nargs="+", default=[],
                    help="test paths or options for --pytest (default: the whole suite)")
    ap.add_argument("--wheel", action="store_true", help="also the first run after a wheel install")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per process")
    args = ap.parse_args(argv)

    import numba
    work = Path(tempfile.mkdtemp(prefix="bench_coldstart_"))
    (work / "_compile_listener.py").write_text(_LISTENER)
    print(f"bench_coldstart: python {sys.version.split()[0]}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load {load_average()}, {time.strftime('%Y-%m-%d %H:%M')}")
    try:
        if not args.skip_readme:
            for j in args.jobs:
                readme_runs(work, j, args.timeout)
        if not args.skip_kernels:
            kernel_profile(work, args.timeout, args.top)
        if args.wheel:
            wheel_run(work, args.timeout)
        if args.pytest:
            pytest_cold(work, args.timeout, args.pytest_args)
        print(f"load average at the end: {load_average()} (on {os.cpu_count()} CPUs)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
