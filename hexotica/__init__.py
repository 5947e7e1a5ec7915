"""Hexotica: an asyncio real-time engine that walks a six-legged robot.

Layers, imports pointing downward only::

    hexotica/cli/       the command line: one module per ``hexotica`` command
    hexotica/node/      the library that wires the layers: bus master, slave node, robot, simulation
    hexotica/control/   kinematics, leg control, error latching, gaits (numpy + plain Python)
    hexotica/devices/   ADC, motor, simulated joints, serial ports, the simulated RS-485 bus
    hexotica/runtime/   fixed-rate tasks, real/precise/virtual clocks, timing statistics
    hexotica/proto/     bytes <-> typed frames; pure, synchronous, no I/O
"""

__version__ = "0.1.0"

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hexotica.control.body import Pose, Twist
    from hexotica.control.posing import BodyPose
    from hexotica.node.modes import (
        Mode,
        PoseOverridden,
        RobotBusy,
        RobotClosed,
        RobotFailed,
        StopOverridden,
    )
    from hexotica.node.robot import Robot
    from hexotica.node.simulated import simulated_robot
    from hexotica.node.telemetry import Snapshot

#: the public API, imported on first use so that ``import hexotica`` (and the command line's
#: ``--help``) stays light
_EXPORTS = {
    "Robot": "hexotica.node.robot",
    "RobotFailed": "hexotica.node.modes",
    "RobotClosed": "hexotica.node.modes",
    "StopOverridden": "hexotica.node.modes",
    "RobotBusy": "hexotica.node.modes",
    "PoseOverridden": "hexotica.node.modes",
    "BodyPose": "hexotica.control.posing",
    "Mode": "hexotica.node.modes",
    "simulated_robot": "hexotica.node.simulated",
    "Pose": "hexotica.control.body",
    "Twist": "hexotica.control.body",
    "Snapshot": "hexotica.node.telemetry",
}

__all__ = ["BodyPose", "Mode", "Pose", "PoseOverridden", "Robot", "RobotBusy", "RobotClosed",
           "RobotFailed", "Snapshot", "StopOverridden", "Twist", "__version__",
           "simulated_robot"]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'hexotica' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
