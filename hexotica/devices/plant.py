"""What the simulation asks of a joint plant, whichever it is.

:class:`~hexotica.devices.SimJoint` (the kinematic plant) and
:class:`~hexotica.devices.physics.PhysicsJoint` (a MuJoCo hinge) both have this surface: the
simulation reads the truth and injects faults through it, the slaves only ever see the
:class:`~hexotica.devices.Backend` in front of it.
"""

from __future__ import annotations

from typing import Protocol

from hexotica.devices.sim_joint import JointFault


class JointPlant(Protocol):
    """One simulated joint: its true state, its motor word, its faults."""

    @property
    def angle(self) -> float:
        """The true joint angle, rad."""
        ...

    @property
    def velocity(self) -> float:
        """The true joint velocity, rad/s."""
        ...

    @property
    def word(self) -> int:
        """The motor word last commanded."""
        ...

    @property
    def braked(self) -> bool: ...

    @property
    def faults(self) -> JointFault: ...

    def pot_count(self) -> int: ...

    def command(self, word: int) -> None: ...

    def set_brake(self, on: bool) -> None: ...

    def inject(self, fault: JointFault) -> None: ...

    def clear(self, fault: JointFault | None = None) -> None: ...

    def set_angle(self, angle: float) -> None: ...
