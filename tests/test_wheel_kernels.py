"""The kernels a wheel ships compiled (setup.py runs scripts/compile_kernels.py on the build
tree): the list of runs reaches every bundled config, format and way of smoothing, and a
package installed from a wheel compiles nothing for any of them, so the first run after
`pip install .` starts at once."""
from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cdpr_slice2traj
from cdpr_slice2traj.config import load_config

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "compile_kernels.py"

# Runs compile_kernels in a fresh process and prints every real compile (numba's
# numba:compile event fires for a compile only, not for a cache load).
_COUNT_COMPILES = r'''
import runpy, sys
import numba.core.event as ev

compiled = []

class Count(ev.Listener):
    def on_start(self, event):
        pass

    def on_end(self, event):
        compiled.append(event.data["dispatcher"].py_func.__qualname__)

ev.register("numba:compile", Count())
sys.argv = [sys.argv[1], sys.argv[2]]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
finally:
    print("compiled:", " ".join(sorted(set(compiled))) or "-")
'''


def _script():
    spec = importlib.util.spec_from_file_location("compile_kernels", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_runs_reach_every_config_command_format_and_smoothing(tmp_path):
    lines = _script().runs(tmp_path)
    configs = {str(p) for p in (ROOT / "configs").glob("*.yaml")}
    for config in configs:
        mine = [ln for ln in lines if config in ln]
        assert {ln[0] for ln in mine} == {"plan", "check", "check-config"}, config
        outputs = {Path(ln[ln.index("-o") + 1]).suffix for ln in mine if ln[0] == "plan"}
        assert outputs == {".csv", ".mcap"}, config
    methods = {load_config(ln[ln.index("-c") + 1]).gcode.smoothing.method
               for ln in lines if ln[0] == "plan"}
    assert methods == {"none", "moving_average", "spline", "blend"}
    readme = ["plan", ROOT / "samples/cura_part.gcode", "-c", ROOT / "configs/laval-3dof.yaml"]
    assert lines[0][:4] == [str(a) for a in readme]


def _wheel_package() -> list[Path] | None:
    """The package's files as a wheel installed them (the distribution's RECORD), if the
    tests import the package from that install; None for the source tree (an editable
    install or PYTHONPATH=src)."""
    try:
        dist = importlib.metadata.distribution("cdpr-plan")
    except importlib.metadata.PackageNotFoundError:
        return None
    init = Path(cdpr_slice2traj.__file__).resolve()
    files = [f for f in dist.files or () if f.parts[0] == "cdpr_slice2traj"]
    if not any(Path(dist.locate_file(f)).resolve() == init for f in files):
        return None
    return [Path(dist.locate_file(f)) for f in files]


@pytest.mark.slow
def test_a_wheel_install_compiles_nothing_on_its_first_runs(tmp_path):
    files = _wheel_package()
    if files is None:
        pytest.skip("the tests import cdpr_slice2traj from the source tree, not from a wheel "
                    "(pip install . or .ci/run installs one)")
    index = [f for f in files if f.suffix == ".nbi"]
    assert index, "the wheel holds no compiled kernels (setup.py did not compile them)"
    # exactly what the wheel installed, in a place nothing else has compiled into
    site, base = tmp_path / "site", Path(cdpr_slice2traj.__file__).resolve().parents[1]
    for f in files:
        copy = site / f.resolve().relative_to(base)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, copy)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    res = subprocess.run([sys.executable, "-c", _COUNT_COMPILES, str(SCRIPT), str(site)],
                         env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip().splitlines()[-1] == "compiled: -", res.stdout[-3000:]
