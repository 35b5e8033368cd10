"""setuptools' build backend, with the package's own dependencies among those of a wheel's
build: setup.py compiles the numba kernels into the wheel, which imports the package."""
import sys
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403  (the rest of the backend, unchanged)

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def get_requires_for_build_wheel(config_settings=None):
    with PYPROJECT.open("rb") as f:
        dependencies = tomllib.load(f)["project"]["dependencies"]
    return _setuptools.get_requires_for_build_wheel(config_settings) + dependencies
