"""numba's reference counting while a print is planned, per calling function (issue 14).

    python benchmarks/profile_refcounts.py [FILE] [-c CONFIG] [--top 30]

perf (profile_kernels.py) shows the time spent in NRT_incref and NRT_decref, the atomic
reference counts numba keeps of every array a compiled function holds, but not who calls
them. Here those two functions count their callers: before anything is compiled, numba's
definitions of them (numba.core.runtime.nrtdynmod, which every compiled module links) get
a few instructions in front that add one to a table slot chosen by the return address.
The print is then planned as ``cdpr-plan -j 1`` does (the front end, every streamed chunk
through planner.plan_subpaths, once to compile and once counted) in a child process with
an empty numba cache, and each return address is attributed to the compiled function
whose code holds it. Prints the total of counted calls and the calls per function, most
first. The counting slows the calls it counts, so the CPU time printed is not a figure.
"""
from __future__ import annotations

import argparse
import bisect
import json
import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
# rows of the table of return addresses (16 B each): two call sites share a row only if
# their addresses agree in these low bits
TABLE_BITS = 24


def _instrument(table_address: int) -> None:
    """Make numba's NRT_incref and NRT_decref count their return addresses in the table
    (2^TABLE_BITS rows of (address, count) uint64) at ``table_address``."""
    from llvmlite import ir
    from numba.core.runtime import nrtdynmod

    i64 = ir.IntType(64)

    def counting(define, name):
        def wrapped(module, atomic):
            define(module, atomic)
            fn = module.get_global(name)
            builder = ir.IRBuilder(fn.blocks[0])
            builder.position_at_start(fn.blocks[0])
            ra_type = ir.FunctionType(ir.IntType(8).as_pointer(), [ir.IntType(32)])
            ra_fn = module.globals.get("llvm.returnaddress") or ir.Function(
                module, ra_type, "llvm.returnaddress")
            ra = builder.ptrtoint(builder.call(ra_fn, [ir.Constant(ir.IntType(32), 0)]), i64)
            row = builder.and_(ra, ir.Constant(i64, (1 << TABLE_BITS) - 1))
            base = builder.inttoptr(ir.Constant(i64, table_address), i64.as_pointer())
            slot = builder.gep(base, [builder.mul(row, ir.Constant(i64, 2))])
            builder.store(ra, slot)
            count = builder.gep(slot, [ir.Constant(i64, 1)])
            builder.store(builder.add(builder.load(count), ir.Constant(i64, 1)), count)
        return wrapped

    nrtdynmod._define_nrt_incref = counting(nrtdynmod._define_nrt_incref, "NRT_incref")
    nrtdynmod._define_nrt_decref = counting(nrtdynmod._define_nrt_decref, "NRT_decref")


def _child(src: str, config: str | None, out: Path) -> None:
    import numpy as np

    table = np.zeros((1 << TABLE_BITS, 2), np.uint64)
    _instrument(table.ctypes.data)
    from cdpr_slice2traj.mtts.planner import plan_subpaths
    sys.path.insert(0, str(HERE))
    from profile_kernels import compiled_functions, planned_chunks, readable

    cfg, chunks, quantum = planned_chunks(src, config)
    plan_subpaths(chunks[0], cfg, quantum_s=quantum)          # compiles every kernel
    warm = table[:, 1].copy()
    for part in chunks:
        plan_subpaths(part, cfg, quantum_s=quantum)
    table[:, 1] -= warm
    del warm
    items = compiled_functions()
    starts = [a for a, _ in items]
    per = Counter()
    for ra, count in table[table[:, 1] > 0].tolist():
        k = bisect.bisect_right(starts, ra) - 1
        per[readable(items[k][1]) if k >= 0 else "(unknown)"] += count
    out.write_text(json.dumps({"chunks": len(chunks), "per": per.most_common()}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gcode", nargs="?", default=None)
    ap.add_argument("-c", "--config", default=None, help="robot config (default: placed)")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(args.gcode, args.config, Path(args.child))
        return 0
    if args.gcode is None:
        from shared_prints import largest_print
        args.gcode = str(largest_print())
    with tempfile.TemporaryDirectory(prefix="profile_refcounts_") as tmp:
        tmp = Path(tmp)
        cmd = [sys.executable, __file__, args.gcode, "--child", str(tmp / "counts.json")]
        if args.config:
            cmd += ["-c", args.config]
        print(f"profile_refcounts: {args.gcode}; compiling every kernel (counting) in a fresh "
              "cache, then planning ...", file=sys.stderr)
        subprocess.run(cmd, env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba")),
                       check=True)
        info = json.loads((tmp / "counts.json").read_text())
    total = sum(n for _, n in info["per"])
    print(f"{Path(args.gcode).name}: {info['chunks']} chunks planned; {total / 1e6:.2f} M calls "
          "of NRT_incref and NRT_decref")
    print(f"\n{'M calls':>8} {'share':>6}  calling function")
    for name, n in info["per"][:args.top]:
        print(f"{n / 1e6:8.2f} {100 * n / total:5.1f}%  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
