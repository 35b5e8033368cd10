"""Run a benchmark script and keep what it printed as a dated result file.

    python benchmarks/record.py bench_plan.py [ARGS...]

writes ``benchmarks/results/<date>_<commit>_<script>.txt``: a header naming the date, the
commit (with ``+dirty`` when the tree has uncommitted changes), the machine and the library
versions, then the script's output as it printed it. Results are data, one file per run:
compare figures only between runs in the same file or made back to back (the machine is
shared and noisy).
"""
from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _versions() -> str:
    out = []
    for name in ("numpy", "numba", "scipy", "toppra"):
        try:
            mod = __import__(name)
            out.append(f"{name} {getattr(mod, '__version__', '?')}")
        except ImportError:
            out.append(f"{name} -")
    return ", ".join(out)


def header(script: str, args: list[str]) -> str:
    commit = _git("rev-parse", "--short=10", "HEAD") or "unknown"
    if _git("status", "--porcelain", "--untracked-files=no"):
        commit += "+dirty"
    return "\n".join([
        f"# benchmark: {script} {' '.join(args)}".rstrip(),
        f"# date: {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"# commit: {commit}",
        f"# machine: {os.cpu_count()} cores, {_cpu_model()}, {platform.system()} {platform.machine()}",
        f"# python {platform.python_version()}; {_versions()}",
        "",
    ])


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    script, args = argv[0], argv[1:]
    path = HERE / script
    if not path.is_file():
        print(f"record.py: no benchmark {script!r} in {HERE}", file=sys.stderr)
        return 2
    head = header(script, args)
    proc = subprocess.run([sys.executable, str(path), *args], cwd=ROOT, capture_output=True,
                          text=True)
    sys.stdout.write(proc.stdout)
    sys.stderr.write(proc.stderr)
    if proc.returncode != 0:
        print(f"record.py: {script} exited {proc.returncode}; nothing recorded", file=sys.stderr)
        return proc.returncode
    day = _dt.date.today().isoformat()
    commit = head.split("# commit: ", 1)[1].split("\n", 1)[0].replace("+", "_")
    out = HERE / "results" / f"{day}_{commit}_{path.stem}.txt"
    out.parent.mkdir(exist_ok=True)
    out.write_text(head + proc.stdout)
    print(f"recorded {out.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
