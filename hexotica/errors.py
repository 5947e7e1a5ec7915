"""The root of every exception that Hexotica raises on purpose.

A leaf module: it imports nothing of ours, so that every layer (``proto`` included, which
otherwise imports nothing else of the package) can derive its errors from one base class and
an embedding application can catch them all with one ``except HexoticaError``.
"""


class HexoticaError(Exception):
    """Base class of all errors raised deliberately by Hexotica."""
