"""Optional compiled build: ``HEXOTICA_MYPYC=1`` compiles the hot leaf modules with mypyc.

Without the variable this file adds nothing: the package is pure Python and needs only what
pyproject.toml lists. With it, the modules in :data:`COMPILED` become C extensions (the pure
sources stay in the wheel as the fallback and as the reference); mypy (the ``test`` extra)
and a C compiler must be present, so build without isolation::

    HEXOTICA_MYPYC=1 pip install --no-build-isolation .

or, into a directory of its own (what ``hexotica bench walk --build`` does)::

    python benchmarks/build_compiled.py build/compiled

The compiled and the pure build walk bit-identically for the same seed (docs/runtime.md).
"""

from __future__ import annotations

import os

from setuptools import setup

#: the leaf modules of the simulation's hot path (the profile in docs/runtime.md names them)
COMPILED = [
    "hexotica/devices/sim_joint.py",
    "hexotica/devices/sim_backend.py",
    "hexotica/devices/adc.py",
    "hexotica/devices/counts.py",
    "hexotica/devices/motor.py",
    "hexotica/control/leg.py",
    "hexotica/control/kinematics.py",
    "hexotica/control/latch.py",
    "hexotica/control/monitors.py",
    "hexotica/control/handlers.py",
    "hexotica/runtime/task.py",
    "hexotica/runtime/stats.py",
    "hexotica/runtime/ticks.py",
    "hexotica/virtual_clock.py",
    "hexotica/devices/simbus.py",
    "hexotica/devices/bus_faults.py",
    "hexotica/control/body.py",
    "hexotica/control/stability.py",
    "hexotica/control/leg_info.py",
    "hexotica/control/odometry.py",
    "hexotica/node/slave.py",
    "hexotica/node/bus_master.py",
    "hexotica/node/simulation.py",
]


def _extensions() -> list[object]:
    if os.environ.get("HEXOTICA_MYPYC", "") not in ("1", "true", "yes"):
        return []
    from mypyc.build import mypycify

    return list(mypycify(COMPILED, opt_level=os.environ.get("HEXOTICA_MYPYC_OPT", "3")))


setup(ext_modules=_extensions())
