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
