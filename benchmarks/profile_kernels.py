"""Where a print's planning CPU goes inside the compiled kernels, per function (issue 14).

    python benchmarks/profile_kernels.py [FILE] [-c CONFIG] [--top 40] [--freq 2000]
    python benchmarks/profile_kernels.py samples/paper_path.csv --repeat 200

Plans FILE (default the largest shared print; placed as the e2e test places it, or with
``-c``; a path CSV such as samples/paper_path.csv works too) as ``cdpr-plan -j 1`` does:
the front end, then every streamed chunk through planner.plan_subpaths (``--repeat``
times: a short path needs more samples), under Linux
``perf record``, and prints the share of the samples taken while planning that fell in
each compiled function (numba's own helpers and the reference counting included), and
in the rest of the process (numpy, the interpreter) as one line.

perf cannot name numba's code: it lives in anonymous memory. So the planning runs in a
child process with an empty numba cache (NUMBA_CACHE_DIR, a new temporary directory),
which compiles every kernel (about two minutes on 2 cores) and so knows the address of
every function it made; the child writes them out, with the CLOCK_MONOTONIC times at
which planning started and ended, and the samples between those times are attributed to
the function whose code they fall in. Functions inlined into their callers (shape's and
the safety net's layers, ``inline="always"``) are counted in the caller. Needs ``perf``
and permission to use it (perf_event_paranoid <= 2 for a process of one's own).
"""
from __future__ import annotations

import argparse
import bisect
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent


def planned_chunks(src: str, config: str | None, rate: float = 1000.0):
    """(config, the chunks ``cdpr-plan -j 1`` plans, the output quantum) of a print or a
    path CSV (placed as the e2e test places it unless ``config`` is given)."""
    from cdpr_slice2traj import pipeline
    from cdpr_slice2traj.config import load_config

    path = Path(src)
    if path.suffix == ".csv":
        from cdpr_slice2traj.frontend.pathcsv import read_path_rows
        cfg = load_config(config or HERE.parents[0] / "configs" / "laval-3dof.yaml")
        tp = pipeline.toolpaths_from_points(*read_path_rows(src, path.read_bytes()))
    else:
        if config:
            cfg = load_config(config)
        else:
            sys.path.insert(0, str(HERE.parents[0] / "tests"))
            from test_e2e_shared_gcode import placed_config
            _, cfg, _ = placed_config(path.read_bytes(), path.name, Path(tempfile.mkdtemp()))
        tp, _ = pipeline.toolpaths_from_gcode(path.read_bytes(), cfg, path.name)
    quantum = pipeline.output_quantum_s(cfg, rate)
    chunks = [w[0] for w in pipeline._work(tp, cfg, tp.points_after_resampling(
        cfg.planner.segment_length_m), pipeline._STREAM_CHUNK_POINTS, quantum, False,
        pipeline._Tally())]
    return cfg, chunks, quantum


def _plan_child(src: str, config: str | None, rate: float, repeat: int, out: Path) -> None:
    """In the child: plan the print with a cold cache, then write the kernels' addresses."""
    from cdpr_slice2traj.mtts.planner import plan_subpaths

    cfg, chunks, quantum = planned_chunks(src, config, rate)
    plan_subpaths(chunks[0], cfg, quantum_s=quantum)          # compiles every kernel
    t0 = time.clock_gettime(time.CLOCK_MONOTONIC)
    cpu0 = time.process_time()
    for _ in range(repeat):
        for part in chunks:
            plan_subpaths(part, cfg, quantum_s=quantum)
    cpu = time.process_time() - cpu0
    t1 = time.clock_gettime(time.CLOCK_MONOTONIC)
    out.write_text(json.dumps({"t0": t0, "t1": t1, "cpu": cpu, "chunks": len(chunks),
                               "funcs": compiled_functions()}))


def compiled_functions() -> list[tuple[int, str]]:
    """(address, symbol) of every function compiled in this process for the package's
    kernels (their callees and numba's helpers included), by address."""
    import numba

    funcs = {}
    for mod in [m for name, m in sys.modules.items() if name.startswith("cdpr_slice2traj")]:
        for obj in vars(mod).values():
            if not isinstance(obj, numba.core.registry.CPUDispatcher):
                continue
            for cres in obj.overloads.values():
                lib = cres.library
                for fn in lib._final_module.functions:
                    if fn.is_declaration or fn.name in funcs:
                        continue
                    try:
                        addr = lib.get_pointer_to_function(fn.name)
                    except Exception:    # not emitted (declared only in this module)
                        continue
                    if addr:
                        funcs[fn.name] = addr
    return sorted((a, n) for n, a in funcs.items())


def readable(symbol: str) -> str:
    """numba's mangled name as module.function (cdpr_slice2traj dropped)."""
    m = re.search(r"_ZN(?:7cpython)?(\d+.*)", symbol)
    if not m:
        return symbol
    s, parts, p = m.group(1), [], 0
    while (d := re.match(r"\d+", s[p:])) is not None:
        n = int(d.group())
        p += len(d.group())
        parts.append(s[p:p + n])
        p += n
    if parts and parts[0] == "cdpr_slice2traj":
        parts = parts[1:]
    # numba's helpers carry their closure path (np.arraymath.np_flatnonzero.<locals>.impl)
    return ".".join(x for x in parts if not x.startswith("_3clocals_3e") and x != "impl") \
        or symbol


def attribute(perf_data: Path, info: dict) -> tuple[Counter, int]:
    """Per function name, the samples taken between the child's planning start and end."""
    starts = [a for a, _ in info["funcs"]]
    names = [readable(n) for _, n in info["funcs"]]
    res = subprocess.run(["perf", "script", "-i", str(perf_data), "-F", "time,ip,sym", "-G"],
                         capture_output=True, text=True, check=True)
    counts, total = Counter(), 0
    for line in res.stdout.splitlines():
        tok = line.split()
        if len(tok) < 2:
            continue
        try:
            t = float(tok[0].rstrip(":"))
            ip = int(tok[1], 16)
        except ValueError:
            continue
        if not info["t0"] <= t <= info["t1"]:
            continue
        total += 1
        k = bisect.bisect_right(starts, ip) - 1
        sym = " ".join(tok[2:])
        if k >= 0 and (sym in ("", "[unknown]")) and ip - starts[k] < 1 << 20:
            counts[names[k]] += 1
        else:
            counts["(not compiled code: numpy, the interpreter, the kernel)"] += 1
    return counts, total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gcode", nargs="?", default=None)
    ap.add_argument("-c", "--config", default=None, help="robot config (default: placed)")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--freq", type=int, default=2000, help="perf's sampling rate (Hz)")
    ap.add_argument("--repeat", type=int, default=1, help="plan the print this many times")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _plan_child(args.gcode, args.config, args.rate, args.repeat, Path(args.child))
        return 0
    if shutil.which("perf") is None:
        sys.exit("profile_kernels: needs Linux perf on PATH")
    if args.gcode is None:
        from shared_prints import largest_print
        args.gcode = str(largest_print())
    with tempfile.TemporaryDirectory(prefix="profile_kernels_") as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba"))
        cmd = [sys.executable, __file__, args.gcode, "--rate", str(args.rate),
               "--repeat", str(args.repeat), "--child", str(tmp / "funcs.json")]
        if args.config:
            cmd += ["-c", args.config]
        print(f"profile_kernels: {args.gcode}; compiling every kernel in a fresh cache, then "
              f"planning under perf at {args.freq} Hz ...", file=sys.stderr)
        subprocess.run(["perf", "record", "-q", "-k", "CLOCK_MONOTONIC", "-F", str(args.freq),
                        "-o", str(tmp / "perf.data"), "--", *cmd], env=env, check=True)
        info = json.loads((tmp / "funcs.json").read_text())
        counts, total = attribute(tmp / "perf.data", info)
    print(f"{Path(args.gcode).name}: {info['chunks']} chunks planned {args.repeat} time(s), "
          f"planning CPU {info['cpu']:.2f} s (under perf), {total} samples while planning; "
          f"{len(info['funcs'])} compiled functions")
    print(f"\n{'share':>6} {'samples':>8}  function")
    for name, n in counts.most_common(args.top):
        print(f"{n / max(total, 1):>6.1%} {n:>8}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
