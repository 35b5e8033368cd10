"""The wheel ships the numba kernels compiled: build_py runs scripts/compile_kernels.py on the
build tree, whose cache (beside each module, in __pycache__) the wheel then holds. The
metadata is in pyproject.toml."""
import hashlib
import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "scripts" / "compile_kernels.py"


def _sources_digest(build_lib: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(build_lib.rglob("*.py")):
        h.update(str(path.relative_to(build_lib)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


class build_py_compiled(build_py):
    def run(self):
        super().run()
        if self.editable_mode or os.environ.get("CDPR_PLAN_NO_PRECOMPILE"):
            return
        build_lib = Path(self.build_lib)
        digest, stamp = _sources_digest(build_lib), build_lib.parent / "kernels-sources.sha256"
        # a kept cache only if no source changed: numba checks only a kernel's own file, so
        # a caller's cache would hold a changed callee from an earlier build (in-tree builds
        # keep build/)
        if not stamp.is_file() or stamp.read_text() != digest:
            for cached in build_lib.rglob("__pycache__/*.nb[ic]"):
                cached.unlink()
            stamp.unlink(missing_ok=True)
        print("compiling the planner's kernels for the wheel (a minute or two) ...", file=sys.stderr)
        if subprocess.run([sys.executable, str(SCRIPT), str(build_lib)]).returncode:
            print("warning: the kernels could not be compiled now; the first run compiles them",
                  file=sys.stderr)
        else:
            stamp.write_text(digest)


setup(cmdclass={"build_py": build_py_compiled})
