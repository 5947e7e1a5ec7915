"""The protocol layer's errors, split the way h11 splits them.

- :class:`LocalProtocolError`: *we* tried to build something the protocol forbids (a field out
  of range, a broadcast of a message that may not be broadcast, encoding an ``Invalid``). It is a
  bug in the caller, raised at construction time so that nothing illegal reaches the wire.
- :class:`RemoteProtocolError`: the *peer* sent something we cannot accept. The streaming
  :class:`~hexotica.proto.Decoder` never raises it (it counts and drops instead); strict helpers
  such as :func:`~hexotica.proto.decode` and the nodes above this layer do.
"""

from hexotica.errors import HexoticaError


class ProtocolError(HexoticaError):
    """Base class of every error of the bus protocol."""


class LocalProtocolError(ProtocolError):
    """We tried to build a frame or message that the protocol forbids."""


class RemoteProtocolError(ProtocolError):
    """The peer sent bytes that are not an acceptable frame or message."""
