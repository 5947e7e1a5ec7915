"""LEG.LIB: one leg's controller, from a via point to motor command words.

Theory of operation
-------------------
Two rates, as the seed's two interrupts (scheduled by :mod:`hexotica.control.handlers`):

- the **trajectory** tick (``leg_handler``, 100 Hz by default) runs :meth:`Leg.move`: it
  integrates the *reference* joint angles ``jt_angle`` with the joint velocities chosen last
  tick, computes where the foot is from the pots (forward kinematics of the measured angles),
  picks a foot velocity toward the desired position (speed along the unit vector, plus a
  course term that pulls the reference back onto the straight line from the previous via
  point), converts it to joint velocities through the damped inverse Jacobian at the
  reference posture, checks workspace and joint speeds (latching ERR_POS_OUT_OF_RNG and
  ERR_MTR_SPD_LTD), and finally asks whether the foot is at the desired position. That
  decision uses the *pots*, never the reference: a leg that cannot get there is never "in
  position".
- the **PD** tick (``leg_handler_pid``, 1 kHz) reads each pot through a first-order low-pass
  filter (8-bit pots are coarse) and commands each motor, in rad/s, with the reference velocity
  plus proportional and derivative corrections toward the reference angle interpolated to now.

The foot velocity is zeroed when the reference is at the target (it never overshoots by more
than one tick), and the PD then settles the real foot onto it; in position is declared when the
measured foot is within ``in_position_tolerance``. A MOVE then brakes the motors; a START
continues to the next via point (0 -> 1 -> 2 -> 3 -> 0 ...).

What SND_STATUS reports (``via_ndx``, ``in_pos``, the move flag) is "the leg was sent to
``via_ndx``; it is there (``in_pos``); it is still under way". A MOVE reports its target until it
arrives, then the same via point in position, stopped. A START reports the via point it last
reached, in position, while it carries on to the next (``target_ndx``); before its first
arrival, its first target, not in position. So a stepping leg's arrivals are observable by a
master that polls (seed ``leg_info_chk_pos``: "the leg reports that it is in the correct
position"), and ``in_pos`` never names a point the foot has not reached: every motion command
clears it first (seed ``leg_start_move``), a refused one included.

The leg's error monitors (:mod:`hexotica.control.monitors`) run every trajectory tick, moving
or not. STOP and FATAL errors stop the leg.

All arithmetic is in plain floats (see ``hexotica bench kinematics`` for why).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hexotica.control.description import LegId, RobotDescription, Side
from hexotica.control.kinematics import LegKinematics, Vec3, inverse
from hexotica.control.latch import ErrorLatch
from hexotica.control.monitors import JointMonitor
from hexotica.devices import Adc, Backend, Motor
from hexotica.proto import ErrorCode
from hexotica.runtime import virtual_clock_of

#: number of ADC samples averaged when the pots are read at the trajectory rate
IDLE_SAMPLES = 4


class Leg:
    """One leg (seed ``leg_struct``), number ``number`` on its slave (its chip select)."""

    def __init__(
        self,
        number: int,
        ident: LegId,
        desc: RobotDescription,
        backend: Backend,
        clock: Callable[[], float],
    ) -> None:
        """Set up the leg (seed ``leg_init``): via points, gains, motors and ADCs on chip
        select ``number``, then read the pots and compute where the foot is."""
        lp, cp = desc.leg, desc.control
        self.number = number
        self.module = ident.module
        self.side = ident.side
        self.clock = clock
        # a virtual loop's clock is read as a field in the PD tick, not called (same number)
        self._vclock = virtual_clock_of(clock)
        self.kin = LegKinematics(lp.geometry)
        self.geometry = lp.geometry
        self.kp, self.kd = cp.kp, cp.kd
        self.course_gain = cp.course_gain
        self.pot_filter = cp.pot_filter
        self.tolerance = lp.in_position_tolerance
        self.max_joint_speed = lp.max_joint_speed
        self.workspace = (lp.workspace_min, lp.workspace_max)
        self.limits = tuple(zip(lp.joint_min, lp.joint_max, strict=True))
        self.pots = [Adc(backend, number, j, desc.pot_k[j], desc.pot_offset[j]) for j in range(3)]
        self.motors = [
            Motor(backend, number, j, desc.motor_k[j], desc.motor_offset[j]) for j in range(3)
        ]
        self.errors = ErrorLatch()
        self.monitors = [JointMonitor(desc.monitor, lo, hi) for lo, hi in self.limits]
        self.via_pts: list[Vec3] = list(lp.via_points)
        # The via points' centre: the point they turn about for a direction of travel.
        self.offset: Vec3 = _mean(self.via_pts)
        self.adj_via_pts: list[Vec3] = list(self.via_pts)
        self.alpha = 0.0
        self.speed = 0.0  # m/s
        #: the via point SND_STATUS reports (seed ``via_ndx``; see the module docstring)
        self.via_ndx = 0
        #: the via point the foot is heading for (differs from via_ndx only while stepping)
        self.target_ndx = 0
        self.in_pos = False
        self.step_flag = False
        self.move_flag = False
        self.jt_angle = [0.0, 0.0, 0.0]  # reference (desired) joint angles
        self.des_jvel = [0.0, 0.0, 0.0]
        self.cmd_speed = [0.0, 0.0, 0.0]  # what the motors were last told, rad/s
        self.act_jvel = [0.0, 0.0, 0.0]
        self.des_pos: Vec3 = self.offset
        self.start_pos: Vec3 = self.offset
        self.des_vel: Vec3 = (0.0, 0.0, 0.0)
        self.act_vel: Vec3 = (0.0, 0.0, 0.0)
        now = clock()
        self._t_traj = now  # when jt_angle was last integrated
        self._t_pd = now
        self._t_kin = now
        self._filter_gains: dict[float, tuple[float, float]] = {}
        # the gains of the last step (dt, a, av): the PD tick's dt repeats, tick after tick
        self._gains_dt = math.nan
        self._gain = 1.0
        self._gain_v = 1.0
        self.act_jt_angle = [p.read_smooth(IDLE_SAMPLES) for p in self.pots]
        self.prv_angle = list(self.act_jt_angle)
        self.cart_pos: Vec3 = self.kin.forward(*self.act_jt_angle)
        for m in self.motors:
            m.stop()

    # ---- state -------------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        """Whether a MOVE or START is in progress (SND_STATUS's move flag)."""
        return self.move_flag or self.step_flag

    # ---- LEG.LIB -----------------------------------------------------------------------

    def kinematics(self) -> Vec3:
        """Foot position from the measured joint angles, and its approximate velocity
        (seed ``leg_kinematics``)."""
        now = self.clock()
        pos = self.kin.forward(*self.act_jt_angle)
        dt = now - self._t_kin
        if dt > 0:
            self.act_vel = _scale(_sub(pos, self.cart_pos), 1.0 / dt)
        self.cart_pos, self._t_kin = pos, now
        return pos

    def inverse_kinematics(self) -> tuple[float, float, float] | None:
        """Joint angles that put the foot at the desired position, or None when no posture
        within the joint ranges does (seed ``leg_inv_kin``)."""
        res = inverse(self.geometry, self.des_pos, self.limits)
        return (float(res.q[0]), float(res.q[1]), float(res.q[2])) if res.reachable else None

    def joint_velocities(self) -> Vec3:
        """Joint velocities for the desired foot velocity, through the damped inverse Jacobian
        at the reference posture (seed ``leg_calc_jt_vel``)."""
        q0, q1, q2 = self.jt_angle
        qd = self.kin.joint_velocities(q0, q1, q2, self.des_vel)
        self.des_jvel = list(qd)
        return qd

    def set_desired_position(self, pos: Vec3) -> None:
        """Store ``pos`` as the next desired foot position (seed ``leg_set_des_pos``)."""
        self.start_pos = self.kin.forward(*self.jt_angle) if self.moving else self.cart_pos
        self.des_pos = (float(pos[0]), float(pos[1]), float(pos[2]))

    def at_desired_position(self) -> bool:
        """Whether the foot, as the pots measure it, is within tolerance of the desired
        position (seed ``leg_chk_des_pos``)."""
        return _norm(_sub(self.des_pos, self.cart_pos)) <= self.tolerance

    def adjust_desired_position(self, delta: Vec3) -> None:
        """Shift the desired position by ``delta`` (seed ``leg_adj_des_pos``)."""
        self.des_pos = _add(self.des_pos, delta)

    def desired_velocity(self, dt: float) -> Vec3:
        """Foot velocity toward the desired position (seed ``leg_calc_des_vel``).

        ``speed`` along the unit vector from the reference foot position to the target,
        limited so as not to pass it within ``dt``, plus ``course_gain`` times the reference's
        deviation from the straight course start -> target, pulling it back onto the line.
        """
        ref = self.kin.forward(*self.jt_angle)
        to_target = _sub(self.des_pos, ref)
        dist = _norm(to_target)
        if dist < 1e-6:
            self.des_vel = (0.0, 0.0, 0.0)
            return self.des_vel
        mag = min(self.speed, dist / dt) if dt > 0 else self.speed
        v = _scale(to_target, mag / dist)
        course = _sub(self.des_pos, self.start_pos)
        length = _norm(course)
        if length > 1e-6:
            u = _scale(course, 1.0 / length)
            rel = _sub(ref, self.start_pos)
            along = _dot(rel, u)
            deviation = _sub(rel, _scale(u, along))
            v = _sub(v, _scale(deviation, self.course_gain))
        self.des_vel = v
        return v

    def update_joint_angles(self, dt: float) -> None:
        """Advance the reference joint angles by the desired joint velocities over ``dt``
        (seed ``leg_updt_jt_angs``)."""
        ja, jv = self.jt_angle, self.des_jvel
        for j in range(3):
            ja[j] += jv[j] * dt

    def read_joint_angles(self, samples: int = 1) -> list[float]:
        """Read the pots (radians, through the ADC conversion) into the low-pass filtered
        measured angles (seed ``leg_read_jt_angs``); also updates the velocity estimate."""
        return self._read_pots(self.clock(), samples)

    def _read_pots(self, now: float, samples: int) -> list[float]:
        dt = now - self._t_pd
        if dt <= 0:
            return self.act_jt_angle
        if dt == self._gains_dt:  # the PD tick's step, as a rule: no lookup
            a, av = self._gain, self._gain_v
        else:
            gains = self._filter_gains.get(dt)
            if gains is None:
                gains = self._filter_gains_for(dt)
            a, av = gains
            self._gains_dt, self._gain, self._gain_v = dt, a, av
        act, prv, vel = self.act_jt_angle, self.prv_angle, self.act_jvel
        for j, pot in enumerate(self.pots):
            raw = pot.read_value() if samples == 1 else pot.read_smooth(samples)
            # one read and one write of each list item (plain floats in the compiled build)
            angle = act[j]
            angle += a * (raw - angle)
            act[j] = angle
            v = vel[j]
            v += av * ((angle - prv[j]) / dt - v)
            vel[j] = v
            prv[j] = angle
        self._t_pd = now
        return act

    def _filter_gains_for(self, dt: float) -> tuple[float, float]:
        """The pot filter's two gains for a step of ``dt``, kept per ``dt``: the PD tick's
        steps take a few dozen distinct float values, so two ``exp`` a read become a lookup."""
        pf = self.pot_filter
        a = 1.0 - math.exp(-dt / pf) if pf > 0 else 1.0
        av = 1.0 - math.exp(-dt / (4 * pf)) if pf > 0 else 1.0
        if len(self._filter_gains) >= 256:
            self._filter_gains.clear()
        self._filter_gains[dt] = (a, av)
        return a, av

    def command_joint_velocities(self) -> bool:
        """Check the desired joint velocities before the PD tick sends them (seed
        ``leg_cmd_jt_vel``).

        The foot outside the workspace box latches ERR_POS_OUT_OF_RNG (STOP); a joint speed
        above ``max_joint_speed`` scales all three down together (keeping the foot's
        direction) and latches ERR_MTR_SPD_LTD (WARNING). Returns False if the leg must stop.
        """
        lo, hi = self.workspace
        for i in range(3):
            if not lo[i] <= self.cart_pos[i] <= hi[i]:
                self.errors.notify(ErrorCode.POS_OUT_OF_RNG, self.number, _worst_joint(self))
                return False
        jv = self.des_jvel
        peak = max(abs(x) for x in jv)
        if peak > self.max_joint_speed:
            worst = max(range(3), key=lambda j: abs(jv[j]))
            self.errors.notify(ErrorCode.MTR_SPD_LTD, self.number, worst)
            k = self.max_joint_speed / peak
            self.des_jvel = [x * k for x in jv]
        return not self.errors.stops_motion

    def adjust_via_points(self, alpha: float) -> None:
        """Turn the via points about their centre for a direction of travel ``alpha`` (rad,
        counter-clockwise seen from above, 0 = forward) (seed ``leg_adj_via_pts``).

        A left leg's frame is the mirror image of a right leg's, so it turns the other way.
        A leg in motion retargets to its current via point, turned.
        """
        a = alpha if self.side == Side.RIGHT else -alpha
        c, s = math.cos(a), math.sin(a)
        ox, oy, _ = self.offset
        self.alpha = alpha
        self.adj_via_pts = [
            (ox + c * (x - ox) - s * (y - oy), oy + s * (x - ox) + c * (y - oy), z)
            for x, y, z in self.via_pts
        ]
        if self.moving:
            self.set_desired_position(self.adj_via_pts[self.target_ndx])

    def start_move(self, position: int, speed_mm_s: float) -> bool:
        """Start moving to via point ``position`` at ``speed_mm_s`` (seed ``leg_start_move``):
        sets the desired position and speed, the move flag, clears in position.

        A target no posture within the joint ranges reaches latches ERR_POS_OUT_OF_RNG and the
        leg does not move (it reports ``position``, not in position, stopped). Returns whether
        the move started.
        """
        self.in_pos = False
        if not self.moving:
            # Take up the reference from where the leg really is.
            self.jt_angle = list(self.act_jt_angle)
            self.des_jvel = [0.0, 0.0, 0.0]
            self._t_traj = self.clock()
        self.via_ndx = self.target_ndx = position
        self.set_desired_position(self.adj_via_pts[position])
        if self.inverse_kinematics() is None:
            self.errors.notify(ErrorCode.POS_OUT_OF_RNG, self.number, 0)
            self.stop()
            return False
        self.speed = speed_mm_s / 1000.0
        self.move_flag = True
        return True

    def start_stepping(self, speed_mm_s: float) -> bool:
        """START_LEG: walk the via points in order from the next one, at ``speed_mm_s``."""
        nxt = (self.via_ndx + 1) % 4 if self.in_pos else self.via_ndx
        if not self.start_move(nxt, speed_mm_s):
            return False
        self.move_flag = False
        self.step_flag = True
        return True

    def stop(self) -> None:
        """Stop every motor (brake), zero the velocities, clear the motion flags (seed
        ``leg_stop``)."""
        for m in self.motors:
            m.stop()
        self.des_jvel = [0.0, 0.0, 0.0]
        self.cmd_speed = [0.0, 0.0, 0.0]
        self.des_vel = (0.0, 0.0, 0.0)
        self.move_flag = self.step_flag = False

    def move(self) -> bool:
        """One trajectory tick of a moving leg (seed ``leg_move``): update the reference
        angles, forward kinematics, desired velocity, joint velocities, check and command
        them; returns whether the foot is in position."""
        now = self.clock()
        dt = now - self._t_traj
        self.update_joint_angles(dt)
        self._t_traj = now
        self.kinematics()
        self.desired_velocity(dt if dt > 0 else 0.01)
        self.joint_velocities()
        if not self.command_joint_velocities():
            self.stop()
            return False
        return self.at_desired_position()

    def trajectory_tick(self) -> None:
        """What ``leg_handler`` does for this leg: step through the via points or move to
        the desired one, and run the error monitors, moving or not."""
        if not self.moving:
            self.read_joint_angles(IDLE_SAMPLES)
            self.kinematics()
        self._monitor()
        if not self.moving:
            return
        if self.move():
            # Arrived at target_ndx: report it, in position (and a START carries on).
            self.via_ndx, self.in_pos = self.target_ndx, True
            if self.step_flag:
                self.target_ndx = (self.target_ndx + 1) % 4
                self.set_desired_position(self.adj_via_pts[self.target_ndx])
            else:
                self.stop()

    def pd_tick(self) -> None:
        """What ``leg_handler_pid`` does for this leg: read the pots and command each motor
        toward the reference angle and velocity (PD), if the leg is moving."""
        if not (self.move_flag or self.step_flag):
            return
        vclock = self._vclock
        now = vclock.now if vclock is not None else self.clock()
        act = self._read_pots(now, 1)
        since = now - self._t_traj
        ja, jv, vel, cmd = self.jt_angle, self.des_jvel, self.act_jvel, self.cmd_speed
        kp, kd = self.kp, self.kd
        motors = self.motors
        for j in range(3):
            u = jv[j] + kp * (ja[j] + jv[j] * since - act[j]) + kd * (jv[j] - vel[j])
            cmd[j] = u
            if motors[j].drive(u):
                self.errors.notify(ErrorCode.MTR_SPD_LTD, self.number, j)

    def _monitor(self) -> None:
        now = self.clock()
        for j, mon in enumerate(self.monitors):
            code = mon.check(now, self.act_jt_angle[j], self.cmd_speed[j])
            if code is not None:
                self.errors.notify(code, self.number, j)
        if self.errors.stops_motion and self.moving:
            self.stop()


def _worst_joint(leg: Leg) -> int:
    """The joint nearest the end of its range: the likeliest culprit of a foot out of range."""

    def margin(j: int) -> float:
        lo, hi = leg.limits[j]
        q = leg.act_jt_angle[j]
        return min(q - lo, hi - q) / (hi - lo)

    return min(range(3), key=margin)


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(a: Vec3, k: float) -> Vec3:
    return (a[0] * k, a[1] * k, a[2] * k)


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a: Vec3) -> float:
    return math.sqrt(_dot(a, a))


def _mean(points: list[Vec3]) -> Vec3:
    n = len(points)
    return (
        sum(p[0] for p in points) / n,
        sum(p[1] for p in points) / n,
        sum(p[2] for p in points) / n,
    )
