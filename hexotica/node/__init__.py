"""The library that wires the layers below it: nodes that talk over a byte stream, and the robot.

- :mod:`~hexotica.node.bus_master`: the bus master of PROTOCOL.md section 3 (``BusMaster``);
- :mod:`~hexotica.node.slave`: the slave node serving a slave's legs (``SlaveNode``);
- :mod:`~hexotica.node.hub`: one simulated line shared over TCP by separate processes;
- :mod:`~hexotica.node.simulation`: the whole robot in one process on a simulated bus.

Nothing here parses a command line or raises a usage error: :mod:`hexotica.cli` does that.
"""
