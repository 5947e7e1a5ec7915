"""Joints in a MuJoCo world: the same motor word and pot, a physical body behind them.

Theory of operation
-------------------
A :class:`PhysicsWorld` is one MuJoCo model and its state, shared by every joint of a robot
(the MJCF of :func:`hexotica.control.mjcf.mjcf`: a free body, 18 hinges with their motors, feet
on a floor). Like :class:`~hexotica.devices.SimJoint` it is pulled, never pushed: every read or
command first calls :meth:`PhysicsWorld.sync`, which runs ``mj_step`` until the world's time
has caught up with ``clock()`` (floor of the loop seconds since the world was made, one step a
model timestep, 1 ms). The motors' controls are held between steps, so the walk does not
depend on who reads when; on a virtual loop the same seed gives the same walk, bit for bit.
This is the only module that imports ``mujoco`` (the ``physics`` extra), and only when a world
is made.

A :class:`PhysicsJoint` is one hinge behind the same surface as the kinematic joint
(:class:`~hexotica.devices.plant.JointPlant`):

- **Motor.** The word becomes the drive fraction that the kinematic plant's steady speed
  follows (:meth:`~hexotica.devices.JointParams.steady_speed` over ``no_load_speed``: offset
  binary, dead band, saturation), written to the hinge's actuator; MuJoCo turns it into torque
  with the back-EMF (``stall u - stall/no_load qdot``, see :mod:`hexotica.control.mjcf`).
- **Brake.** The control goes to 0 and the hinge gets a dry friction (``frictionloss``) of the
  brake's holding torque: it holds the load up to that, and slips beyond.
- **Pot.** ``count_for(angle + noise)``, the ADC path of :func:`hexotica.devices.adc.count_for`,
  with the same seeded Gaussian noise (``pot_noise_counts`` counts) as the kinematic pot.
- **Faults.** BLOCKED holds the hinge with a :data:`JAM_TORQUE` friction; POT_DISCONNECTED reads
  the 0 rail; DEAD_MOTOR zeroes the drive whatever the word (and the brake does nothing);
  RUNAWAY drives at ``runaway_duty``.

:class:`PhysicsBackend` wires joints to (chip select, device) addresses like
:class:`~hexotica.devices.SimBackend`, through the four :class:`~hexotica.devices.Backend`
methods only (no direct joint hand-out: that shortcut is the kinematic plant's).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence
from typing import Any

from hexotica.devices.adc import count_for
from hexotica.devices.backend import DeviceError
from hexotica.devices.sim_joint import JointFault, JointParams
from hexotica.virtual_clock import VirtualClock

#: the friction torque (N m) that holds a BLOCKED joint: a jam, not a brake
JAM_TORQUE = 1000.0


#: MuJoCo's last warnings (its default handler prints them and appends them to a
#: MUJOCO_LOG.TXT in the working directory; ours keeps them for the world's own message)
_WARNINGS: list[str] = []


def _warned(text: str) -> None:
    del _WARNINGS[:-9]
    _WARNINGS.append(text)


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # the physics extra is not installed
        raise DeviceError(
            f"the MuJoCo physics needs the 'mujoco' package (pip install "
            f"'hexotica[physics]'): {exc}") from None
    if mujoco.get_mju_user_warning() is None:  # an application's own handler stays
        mujoco.set_mju_user_warning(_warned)
    return mujoco


class PhysicsWorld:
    """One MuJoCo world stepped up to ``clock()`` on demand (see the module docstring).

    ``xml`` is an MJCF model; ``keyframe`` (if it names one) is the state it starts in.
    """

    def __init__(self, xml: str, clock: Callable[[], float], *, keyframe: str | None = None,
                 floor: str = "floor", body: str = "body",
                 fast_clock: VirtualClock | None = None) -> None:
        mj = self._mj = _mujoco()
        self.model = mj.MjModel.from_xml_string(xml)
        self.data = mj.MjData(self.model)
        if keyframe is not None:
            mj.mj_resetDataKeyframe(self.model, self.data, self._id("key", keyframe))
        mj.mj_forward(self.model, self.data)
        self._step = mj.mj_step
        self._clock = clock
        self._vclock = fast_clock  # the virtual loop's clock, read as a field (injected)
        self.t0 = clock()
        self.dt = float(self.model.opt.timestep)
        #: mj_step calls so far; the world's time is t0 + steps * dt
        self.steps = 0
        #: the clock reading from which the next step is due (a joint checks it before it
        #: calls :meth:`sync`: most reads find the world in step)
        self.next_due = self._due_at(1)
        self._floor = self._id("geom", floor)
        self._body = self._id("geom", body)
        self._unstable = [self.data.warning[w] for w in (
            mj.mjtWarning.mjWARN_BADQPOS, mj.mjtWarning.mjWARN_BADQVEL,
            mj.mjtWarning.mjWARN_BADQACC)]
        #: why the world stopped stepping (it diverged), or None
        self.diverged: str | None = None

    def _id(self, kind: str, name: str) -> int:
        mj = self._mj
        obj = {"geom": mj.mjtObj.mjOBJ_GEOM, "site": mj.mjtObj.mjOBJ_SITE,
               "joint": mj.mjtObj.mjOBJ_JOINT, "actuator": mj.mjtObj.mjOBJ_ACTUATOR,
               "key": mj.mjtObj.mjOBJ_KEY}[kind]
        i = int(mj.mj_name2id(self.model, obj, name))
        if i < 0:
            raise DeviceError(f"the MuJoCo model has no {kind} {name!r}")
        return i

    def _due_at(self, steps: int) -> float:
        # the 1e-6 of a step absorbs the float error of a clock that counts in other units
        return self.t0 + (steps - 1e-6) * self.dt

    def now(self) -> float:
        vclock = self._vclock
        return vclock.now if vclock is not None else self._clock()

    def sync(self) -> None:
        """Step until the world's time is the clock's (to the step below it)."""
        now = self.now()
        if now < self.next_due or self.diverged is not None:
            return
        due = int((now - self.t0) / self.dt + 1e-6)
        steps = self.steps
        if due > steps:
            step, model, data = self._step, self.model, self.data
            qpos, qvel, qacc = self._unstable
            for k in range(steps + 1, due + 1):
                step(model, data)
                if qpos.number or qvel.number or qacc.number:
                    # MuJoCo has reset the state to the model's: what follows would be a lie,
                    # so the world stops here (every read sees this instant) and says so
                    self.steps = k
                    said = f": {_WARNINGS[-1]}" if _WARNINGS else ""
                    self.diverged = (f"the MuJoCo simulation diverged at {k * self.dt:.3f} s "
                                     f"(NaN or huge positions, velocities or accelerations"
                                     f"{said}); the world stopped there")
                    self.next_due = math.inf
                    return
            self.steps = due
            self.next_due = self._due_at(due + 1)

    def forward(self) -> None:
        """Recompute the derived quantities after the state was set by hand."""
        self._mj.mj_forward(self.model, self.data)

    def joint(self, name: str, actuator: str, params: JointParams, rng: random.Random,
              brake_torque: float) -> PhysicsJoint:
        """The :class:`PhysicsJoint` of hinge ``name`` driven by ``actuator``, whose brake
        holds ``brake_torque`` (N m)."""
        j = self._id("joint", name)
        return PhysicsJoint(self, int(self.model.jnt_qposadr[j]), int(self.model.jnt_dofadr[j]),
                            self._id("actuator", actuator), params, rng, brake_torque)

    # -- the truth --------------------------------------------------------------------------

    def body_pose(self) -> tuple[float, float, float, float, float, float]:
        """The free body now: x, y, z (m, world frame, z up from the floor), roll, pitch, yaw
        (rad, intrinsic z-y-x)."""
        self.sync()
        x, y, z, qw, qx, qy, qz = (float(v) for v in self.data.qpos[:7])
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return x, y, z, roll, pitch, yaw

    def site_ids(self, names: Sequence[str]) -> list[int]:
        return [self._id("site", n) for n in names]

    def geom_ids(self, names: Sequence[str]) -> list[int]:
        return [self._id("geom", n) for n in names]

    def floor_contacts(self) -> set[int]:
        """The geoms touching the floor now."""
        self.sync()
        data, floor = self.data, self._floor
        out: set[int] = set()
        for k in range(int(data.ncon)):
            g1, g2 = (int(g) for g in data.contact.geom[k])
            if g1 == floor:
                out.add(g2)
            elif g2 == floor:
                out.add(g1)
        return out

    def body_on_floor(self, touching: set[int]) -> bool:
        return self._body in touching

    def site_speed(self, site: int) -> tuple[float, float, float]:
        """The world-frame linear velocity of ``site`` now (m/s)."""
        import numpy as np

        self.sync()
        res = np.zeros(6)
        self._mj.mj_objectVelocity(self.model, self.data, self._mj.mjtObj.mjOBJ_SITE, site,
                                   res, 0)
        return float(res[3]), float(res[4]), float(res[5])

    def site_position(self, site: int) -> tuple[float, float, float]:
        self.sync()
        x, y, z = (float(v) for v in self.data.site_xpos[site])
        return x, y, z


class PhysicsJoint:
    """One hinge of a :class:`PhysicsWorld` behind the kinematic joint's surface.

    The hot path (:meth:`pot_count`, :meth:`command`) keeps to plain floats and booleans, as
    :class:`~hexotica.devices.SimJoint` does: the fault flags are mirrored into booleans, the
    drive of each word is computed once, and the actuator's control and the hinge's friction
    are written to MuJoCo only when they change.
    """

    def __init__(self, world: PhysicsWorld, qpos: int, dof: int, actuator: int,
                 params: JointParams, rng: random.Random, brake_torque: float) -> None:
        self.params = params
        self._world = world
        self._qpos = qpos
        self._dof = dof
        self._act = actuator
        self._gauss = rng.gauss
        self._sigma = params.pot_noise_counts
        self._pot_k = params.pot_k
        self._pot_offset = params.pot_offset
        self._word = params.zero_word
        self._brake = False
        self._faults = JointFault.NONE
        self._blocked = self._pot_open = self._no_drive = self._runaway = False
        scale = params.no_load_speed
        #: the drive fraction -1..1 each word 0..255 asks for (no fault, no brake)
        self._drive = [params.steady_speed(max(-1.0, min(1.0, (w - params.zero_word)
                                                         / params.full_scale_words))) / scale
                       for w in range(256)]
        self._runaway_drive = params.steady_speed(params.runaway_duty) / scale
        self._brake_torque = brake_torque
        # the arrays MuJoCo reads and writes in place (views: they live as long as the world)
        self._qpos_a = world.data.qpos
        self._qvel_a = world.data.qvel
        self._ctrl_a = world.data.ctrl
        self._friction_a = world.model.dof_frictionloss
        self._u = math.nan
        self._hold = math.nan
        self.set_angle(params.initial_angle)
        self._apply()

    @property
    def angle(self) -> float:
        self._world.sync()
        return float(self._qpos_a[self._qpos])

    @property
    def velocity(self) -> float:
        self._world.sync()
        return float(self._qvel_a[self._dof])

    @property
    def word(self) -> int:
        return self._word

    @property
    def braked(self) -> bool:
        return self._brake

    @property
    def faults(self) -> JointFault:
        return self._faults

    def pot_count(self) -> int:
        """One ADC conversion of the pot, 0..255 (seeded noise, the ADC's rounding)."""
        world = self._world
        if world.now() >= world.next_due:
            world.sync()
        if self._pot_open:
            return 0
        angle = float(self._qpos_a[self._qpos])
        if self._sigma > 0:
            angle += self._gauss(0.0, self._sigma) * self._pot_k
        return count_for(angle, self._pot_k, self._pot_offset)

    def command(self, word: int) -> None:
        """Latch a motor word (0..255); it drives from the next step on."""
        world = self._world
        if world.now() >= world.next_due:
            world.sync()
        self._word = word
        if self._brake or self._no_drive or self._blocked or not 0 <= word <= 255:
            self._apply()
            return
        u = self._drive[word]
        if u != self._u:
            self._u = u
            self._ctrl_a[self._act] = u
        if self._hold != 0.0:
            self._apply()

    def set_brake(self, on: bool) -> None:
        self._world.sync()
        self._brake = on
        self._apply()

    def inject(self, fault: JointFault) -> None:
        """Add ``fault`` (one or several flags) from now on."""
        self._world.sync()
        self._set_faults(self._faults | fault)

    def clear(self, fault: JointFault | None = None) -> None:
        """Remove ``fault``, or every fault when None."""
        self._world.sync()
        self._set_faults(JointFault.NONE if fault is None else self._faults & ~fault)

    def set_angle(self, angle: float) -> None:
        """Move the hinge by hand (tests, the start posture); its velocity becomes zero."""
        world = self._world
        world.sync()
        p = self.params
        self._qpos_a[self._qpos] = min(max(angle, p.min_angle), p.max_angle)
        self._qvel_a[self._dof] = 0.0
        world.forward()

    def _set_faults(self, faults: JointFault) -> None:
        self._faults = faults
        self._blocked = JointFault.BLOCKED in faults
        self._pot_open = JointFault.POT_DISCONNECTED in faults
        self._runaway = JointFault.RUNAWAY in faults
        self._no_drive = self._runaway or JointFault.DEAD_MOTOR in faults
        self._apply()

    def _apply(self) -> None:
        if self._runaway:
            u = self._runaway_drive
        elif self._no_drive or self._brake or self._blocked or not 0 <= self._word <= 255:
            u = 0.0
        else:
            u = self._drive[self._word]
        if self._blocked:
            hold = JAM_TORQUE
        elif self._brake and not self._no_drive:
            hold = self._brake_torque
        else:
            hold = 0.0
        if u != self._u:
            self._u = u
            self._ctrl_a[self._act] = u
        if hold != self._hold:
            self._hold = hold
            self._friction_a[self._dof] = hold


class PhysicsBackend:
    """Motor control cards whose devices are :class:`PhysicsJoint` s (see the module
    docstring); an address no joint was added at raises :class:`DeviceError`."""

    def __init__(self) -> None:
        self._adcs: dict[tuple[int, int], PhysicsJoint] = {}
        self._motors: dict[tuple[int, int], PhysicsJoint] = {}
        #: how many times each chip select's ADC reset line was pulsed
        self.resets: dict[int, int] = {}

    def add_joint(self, cs: int, adc_device: int, motor_device: int,
                  joint: PhysicsJoint) -> None:
        for table, device, what in ((self._adcs, adc_device, "ADC"),
                                    (self._motors, motor_device, "motor")):
            if (cs, device) in table:
                raise DeviceError(f"{what} cs {cs} device {device} is already wired")
        self._adcs[cs, adc_device] = joint
        self._motors[cs, motor_device] = joint

    def _at(self, table: dict[tuple[int, int], PhysicsJoint], what: str, cs: int,
            device: int) -> PhysicsJoint:
        try:
            return table[cs, device]
        except KeyError:
            raise DeviceError(f"no {what} at cs {cs} device {device}") from None

    def adc_read(self, cs: int, device: int) -> int:
        return self._at(self._adcs, "ADC", cs, device).pot_count()

    def adc_reset(self, cs: int) -> None:
        self.resets[cs] = self.resets.get(cs, 0) + 1

    def motor_write(self, cs: int, device: int, word: int) -> None:
        if not 0 <= word <= 255:
            raise DeviceError(f"motor word {word} at cs {cs} device {device} is not 0..255")
        self._at(self._motors, "motor", cs, device).command(word)

    def motor_brake(self, cs: int, device: int, on: bool) -> None:
        self._at(self._motors, "motor", cs, device).set_brake(on)
