"""Everything that touches hardware or pretends to: ADC, motor, joint plant, links, the bus.

- :class:`Backend` is the seam a real board driver implements; :class:`SimBackend` (the
  default) wires :class:`SimJoint` plants behind it.
- :class:`Adc` and :class:`Motor` are ADC.LIB and MOTOR.LIB.
- :class:`ByteStream` is what nodes talk over: :func:`stream_pair` (in memory),
  :func:`open_serial` (pyserial-asyncio: ports and URLs), :class:`SimBus` drops.
- The fast paths a simulation offers are declared, not probed: :class:`JointShortcuts` (a
  backend's joints, called directly), :class:`CallbackStream` (deliveries by callback),
  :class:`StampedStream` (arrival times); the joint's clock is injected, a virtual loop's
  :class:`~hexotica.virtual_clock.VirtualClock` as its fast clock.
"""

from hexotica.devices.adc import Adc
from hexotica.devices.backend import Backend, DeviceError, JointShortcuts
from hexotica.devices.bus_faults import BusFaults, BusStats
from hexotica.devices.motor import Motor, MotorCommand
from hexotica.devices.serial_port import SerialPortError, SerialStream, open_serial
from hexotica.devices.sim_backend import SimBackend
from hexotica.devices.sim_joint import JointFault, JointParams, SimJoint
from hexotica.devices.simbus import Drop, SimBus
from hexotica.devices.streams import (
    ByteStream,
    CallbackStream,
    EchoSuppressed,
    LinkClosed,
    LinkError,
    MemoryStream,
    StampedStream,
    stream_pair,
)

__all__ = [
    "Adc",
    "Backend",
    "BusFaults",
    "BusStats",
    "ByteStream",
    "CallbackStream",
    "DeviceError",
    "Drop",
    "EchoSuppressed",
    "JointFault",
    "JointParams",
    "JointShortcuts",
    "LinkClosed",
    "LinkError",
    "MemoryStream",
    "Motor",
    "MotorCommand",
    "SerialPortError",
    "SerialStream",
    "SimBackend",
    "SimBus",
    "SimJoint",
    "StampedStream",
    "open_serial",
    "stream_pair",
]
