"""Hypothesis strategies for the protocol tests: every message over its full field ranges."""

from __future__ import annotations

import binascii

from cobs import cobs
from hypothesis import strategies as st

from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Dirn,
    ErrorRecord,
    Frame,
    Instruction,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
    encode,
)

u8 = st.integers(0, 255)
one_leg = st.integers(0, 254)
any_leg = st.integers(0, 255)
vias = st.integers(0, 3)
#: radians: every wire value exactly, and arbitrary floats inside the allowed range
alphas = st.integers(-31416, 31416).map(lambda u: u / 10_000) | st.floats(-3.1416, 3.1416)
error_records = st.builds(ErrorRecord, u8, u8, u8, st.sampled_from(Severity), st.booleans())

requests = st.one_of(
    st.builds(MoveLeg, one_leg, vias, u8),
    st.builds(StartLeg, any_leg, u8),
    st.builds(StopLeg, any_leg),
    st.builds(ReqStatus, one_leg),
    st.builds(Dirn, any_leg, alphas),
    st.just(Quit()),
)
acked = [Instruction.MOVE_LEG, Instruction.START_LEG, Instruction.STOP_LEG, Instruction.DIRN]
replies = st.one_of(
    st.builds(Ack, st.sampled_from([*acked, Instruction.QUIT])),
    st.builds(Nak, u8, st.sampled_from(NakReason)),
    st.builds(SndStatus, one_leg, vias, st.booleans(), st.booleans(), error_records),
)
broadcasts = st.one_of(
    st.just(StopLeg(ALL_LEGS)), st.builds(Dirn, st.just(ALL_LEGS), alphas), st.just(Quit())
)
slaves = st.integers(1, 255)

frames = st.one_of(
    st.builds(Frame, slaves, u8, requests),
    st.builds(lambda a, s, m: Frame(a, s, m, reply=True), slaves, u8, replies),
    st.builds(lambda s, m: Frame(0, s, m, broadcast=True), u8, broadcasts),
)
wires = frames.map(encode)

#: bytes that are likely to be meaningful to a decoder: delimiters, small codes, 0xFF
garbage = st.binary(max_size=80) | st.lists(
    st.sampled_from([0, 1, 2, 0xFF, 0x40, 0x60]), max_size=40
).map(bytes)


@st.composite
def crc_valid_pieces(draw: st.DrawFn) -> bytes:
    """COBS pieces whose CRC and length are right but whose header and payload are arbitrary:
    they reach the ctl, address and message checks that random bytes never get past."""
    ctl = draw(st.sampled_from([0x40, 0x60, 0x50, 0x68, 0x70, 0x48, 0x58, 0x41, 0x00, 0xC0]) | u8)
    addr = draw(st.sampled_from([0, 1, 255]) | u8)
    instruction = draw(st.integers(0, 8) | u8)
    args = draw(st.lists(st.sampled_from([0, 1, 2, 3, 4, 0xFE, 0xFF]) | u8, max_size=39))
    payload = bytes([instruction, *args])
    length = (
        draw(st.just(len(payload)) | st.integers(0, 255)) if draw(st.booleans()) else len(payload)
    )
    raw = bytes([ctl, addr, draw(u8), length]) + payload
    raw += binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big")
    piece: bytes = cobs.encode(raw)
    return piece
