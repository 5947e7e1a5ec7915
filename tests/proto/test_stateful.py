"""A model-based test of the decoder: send frames and garbage, damage bits, feed in any cuts."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from hexotica.proto import MAX_WIRE_RUN, Decoder, Frame, encode
from tests.proto.strategies import frames, garbage


@dataclass
class Sent:
    data: bytearray
    frame: Frame | None  # None for garbage
    damaged: bool = False


class DecoderMachine(RuleBasedStateMachine):
    """Model: the line is a list of segments. Every frame that was not damaged must come out,
    in order; a damaged one may come out only unchanged; garbage never forges a frame."""

    def __init__(self) -> None:
        super().__init__()
        self.decoder = Decoder()
        self.line: list[Sent] = []  # everything sent, in order
        self.fed = 0  # bytes of the concatenated line already fed
        self.out: list[Frame] = []

    def _line(self) -> bytes:
        return b"".join(bytes(s.data) for s in self.line)

    @rule(frame=frames)
    def send_frame(self, frame: Frame) -> None:
        self.line.append(Sent(bytearray(encode(frame)), frame))

    @rule(junk=garbage)
    def send_garbage(self, junk: bytes) -> None:
        self.line.append(Sent(bytearray(junk), None))

    @precondition(lambda self: self.fed < len(self._line()))
    @rule(data=st.data())
    def flip_a_bit_not_yet_fed(self, data: st.DataObject) -> None:
        # choose a byte of the unfed tail; note which segment it damages
        total = len(self._line())
        pos = data.draw(st.integers(self.fed, total - 1), label="position")
        bit = data.draw(st.integers(0, 7), label="bit")
        start = 0
        for seg in self.line:
            if pos < start + len(seg.data):
                seg.data[pos - start] ^= 1 << bit
                seg.damaged = seg.frame is not None
                return
            start += len(seg.data)

    @rule(data=st.data())
    def feed_some(self, data: st.DataObject) -> None:
        line = self._line()
        end = data.draw(st.integers(self.fed, len(line)), label="feed up to")
        self.out += self.decoder.feed(line[self.fed : end])
        self.fed = end

    @invariant()
    def buffer_is_bounded(self) -> None:
        assert self.decoder.buffered <= MAX_WIRE_RUN

    @invariant()
    def counters_match_the_output(self) -> None:
        stats = self.decoder.stats
        assert stats.frames + stats.invalid == len(self.out)

    def teardown(self) -> None:
        line = self._line()
        self.out += self.decoder.feed(line[self.fed :] + b"\0")
        sent = [s.frame for s in self.line if s.frame is not None]
        intact = [s.frame for s in self.line if s.frame is not None and not s.damaged]
        it = iter(self.out)
        assert all(any(f == o for o in it) for f in intact), "an intact frame was lost"
        it = iter(sent)
        assert all(any(o == f for f in it) for o in self.out), "a frame came out that was not sent"


TestDecoderMachine = DecoderMachine.TestCase
