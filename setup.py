"""The wheel ships the numba kernels compiled: build_py runs scripts/compile_kernels.py on the
build tree, whose cache (beside each module, in __pycache__) the wheel then holds. The
metadata is in pyproject.toml."""
import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "scripts" / "compile_kernels.py"


class build_py_compiled(build_py):
    def run(self):
        super().run()
        if self.editable_mode or os.environ.get("CDPR_PLAN_NO_PRECOMPILE"):
            return
        # from nothing: numba checks only a kernel's own file, so a kept cache of a caller
        # would hold a callee from an earlier build (in-tree builds keep build/)
        for cached in Path(self.build_lib).rglob("__pycache__/*.nb[ic]"):
            cached.unlink()
        print("compiling the planner's kernels for the wheel (a minute or two) ...", file=sys.stderr)
        done = subprocess.run([sys.executable, str(SCRIPT), self.build_lib]).returncode
        if done:
            print("warning: the kernels could not be compiled now; the first run compiles them",
                  file=sys.stderr)


setup(cmdclass={"build_py": build_py_compiled})
