"""A child process on a pseudo-terminal, and its screen as a terminal would show it.

:class:`Terminal` starts a command with a pty as its stdin, stdout and stderr (the size set, so
rich and prompt_toolkit see a real terminal), feeds everything it writes to pyte (a VT100
emulator), and lets a test wait for the screen to show something, with a deadline and the screen
in the failure message. Content is checked, never timing: a slow machine only takes longer.
"""

from __future__ import annotations

import fcntl
import os
import queue
import re
import struct
import subprocess
import termios
import threading
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import pyte
import pytest

T = TypeVar("T")

#: the bytes a terminal sends for these keys (xterm, normal cursor mode)
KEY_BYTES = {"up": b"\x1b[A", "down": b"\x1b[B", "right": b"\x1b[C", "left": b"\x1b[D",
             "space": b" ", "ctrl-c": b"\x03"}


class Terminal:
    def __init__(self, argv: Sequence[str], *, cols: int = 110, rows: int = 40,
                 env: dict[str, str] | None = None, cwd: str | None = None) -> None:
        master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        child_env = {k: v for k, v in os.environ.items()
                     if k not in {"FORCE_COLOR", "NO_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE"}}
        child_env.update(TERM="xterm-256color", COLUMNS=str(cols), LINES=str(rows), **(env or {}))
        self.proc = subprocess.Popen(list(argv), stdin=slave, stdout=slave, stderr=slave,
                                     env=child_env, cwd=cwd, start_new_session=True)
        os.close(slave)
        self.fd = master
        self.screen = pyte.Screen(cols, rows)
        self.stream = pyte.ByteStream(self.screen)
        self.eof = False
        self.output = b""
        # read all the time, as a terminal does: a child whose writes block is not what we test
        self._chunks: queue.Queue[bytes] = queue.Queue()
        self._reader = threading.Thread(target=self._read, name="pty reader", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.fd, 65536)
            except OSError:  # EIO: the child closed its side
                data = b""
            self._chunks.put(data)
            if not data:
                return

    def _pump(self, timeout: float) -> None:
        if self.eof:
            time.sleep(min(timeout, 0.05))
            return
        try:
            data = self._chunks.get(timeout=timeout)
        except queue.Empty:
            return
        if not data:
            self.eof = True
            return
        self.output += data
        self.stream.feed(data)

    @property
    def text(self) -> str:
        return "\n".join(line.rstrip() for line in self.screen.display)

    def wait_for(self, what: str, found: Callable[[str], T | None], timeout: float = 60.0) -> T:
        """Read until ``found(screen text)`` is not None (returned); fail after ``timeout``."""
        deadline = time.monotonic() + timeout
        while True:
            got = found(self.text)
            if got is not None:
                return got
            if time.monotonic() > deadline or (self.eof and self.proc.poll() is not None):
                pytest.fail(f"{what}: not on the screen within {timeout:g} s "
                            f"(exit status {self.proc.poll()}); screen:\n{self.text}")
            self._pump(0.1)

    def wait_text(self, pattern: str, timeout: float = 60.0) -> re.Match[str]:
        return self.wait_for(repr(pattern), lambda text: re.search(pattern, text), timeout)

    def press(self, key: str) -> None:
        os.write(self.fd, KEY_BYTES.get(key, key.encode()))

    def wait_exit(self, timeout: float = 60.0) -> int:
        deadline = time.monotonic() + timeout
        while self.proc.poll() is None:
            if time.monotonic() > deadline:
                pytest.fail(f"still running {timeout:g} s after being told to end; "
                            f"screen:\n{self.text}")
            self._pump(0.1)
        while not self.eof and time.monotonic() < deadline:  # what it wrote last
            self._pump(0.1)
        return self.proc.returncode

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(30)
        self._reader.join(30)  # it ends at EOF, once the child is gone
        os.close(self.fd)
