"""The live view: a web page of the walking robot, served from the engine's own loop.

- :mod:`~hexotica.view.server`: :class:`ViewServer` (``async with ViewServer(robot, host,
  port) as view``), the websocket ``/ws``, its security (loopback, Origin, token);
- :mod:`~hexotica.view.frames`: what the page is sent (geometry, frames, history);
- :mod:`~hexotica.view.replay`: a recording's snapshots played back (``hexotica replay``);
- ``static/``: the page itself (HTML, plain JavaScript on canvases, CSS), the project's own.

docs/view.md describes the page, the messages and the security rules.
"""

from hexotica.view.replay import Replay, Rewind
from hexotica.view.server import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    LiveRobot,
    ViewError,
    ViewServer,
    is_loopback,
    parse_address,
)

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LiveRobot",
    "Replay",
    "Rewind",
    "ViewError",
    "ViewServer",
    "is_loopback",
    "parse_address",
]
