"""The derived fast path must be construct, exactly: same bytes, same values, same refusals."""

from typing import Any

import construct as cs
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.proto import schema as sc
from hexotica.proto.framing import _CTL_BYTE, _CTL_MEANING
from hexotica.proto.messages import REPLIES, REQUESTS, ErrorRecord

CLASSES: tuple[type[Any], ...] = (ErrorRecord, *REQUESTS.values(), *REPLIES)
SCHEMAS = {cls.__name__: cls.SCHEMA for cls in CLASSES}


@pytest.mark.parametrize("name", SCHEMAS)
def test_derived_layout_has_the_construct_size(name: str) -> None:
    schema = SCHEMAS[name]
    layout = sc.derive(schema)
    sample = sc._sample(layout, 0)
    assert len(schema.build(sc._nest(layout, sample))) == layout.size


@given(st.sampled_from(sorted(SCHEMAS)), st.data())
def test_struct_and_construct_agree_on_every_valid_value(name: str, data: st.DataObject) -> None:
    schema = SCHEMAS[name]
    layout = sc.derive(schema)
    values = tuple(data.draw(st.sampled_from(sorted(f.valids))) for f in layout.fields)
    wire = layout.struct.pack(*values)
    assert schema.build(sc._nest(layout, values)) == wire
    assert sc.flatten(layout, schema.parse(wire)) == values


@given(st.sampled_from(sorted(SCHEMAS)), st.data())
def test_struct_checks_refuse_exactly_what_construct_refuses(
    name: str, data: st.DataObject
) -> None:
    schema = SCHEMAS[name]
    layout = sc.derive(schema)
    size = st.just(layout.size) | st.integers(0, 12)
    blob = data.draw(size.flatmap(lambda n: st.binary(min_size=n, max_size=n)))
    try:
        parsed = schema.parse(blob)
    except cs.ConstructError:
        parsed = None
    if len(blob) != layout.size:
        assert parsed is None
        return
    values = layout.struct.unpack(blob)
    accepted = layout.first_invalid(values) is None
    assert accepted == (parsed is not None)
    if parsed is not None:
        assert sc.flatten(layout, parsed) == values


def test_ctl_table_matches_construct_for_all_256_bytes() -> None:
    for byte in range(256):
        c = sc.CTL.parse(bytes([byte]))
        meaning = _CTL_MEANING[byte]
        ok = c.version == 1 and c.reserved == 0 and not (c.reply and c.broadcast)
        ok = ok and not (c.nak and not c.reply)
        assert (meaning == (c.reply, c.broadcast, c.nak)) == ok
    assert _CTL_BYTE[False, False, False] == 0x40
    assert _CTL_BYTE[True, False, False] == 0x60
    assert _CTL_BYTE[False, True, False] == 0x50
    assert _CTL_BYTE[True, False, True] == 0x68


def test_header_layout_is_four_bytes_and_crc_is_big_endian() -> None:
    assert sc.HEADER_LAYOUT.format == ">BBBB"
    assert sc.CRC_STRUCT.format == ">H"


@pytest.mark.parametrize(
    ("schema", "says"),
    [
        (cs.Struct("x" / cs.Int16ul), "only big-endian"),
        (cs.Struct("x" / cs.Bytes(3)), "no struct equivalent"),
        (cs.Struct(cs.Int8ub), "unnamed field"),
        (cs.Struct(cs.Terminated, "x" / cs.Int8ub), "Terminated must be the last"),
    ],
)
def test_derive_refuses_what_struct_cannot_mirror(schema: object, says: str) -> None:
    with pytest.raises(TypeError, match=says):
        sc.derive(schema)


def test_self_check_catches_a_layout_that_drifted() -> None:
    layout = sc.derive(sc.DIRN)
    drifted = sc.Layout(layout.fields, __import__("struct").Struct("<BBh"))
    with pytest.raises(AssertionError, match="disagree"):
        sc.self_check(sc.DIRN, drifted)
