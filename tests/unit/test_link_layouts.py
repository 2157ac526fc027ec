"""Message layouts: the table agrees with the dialect (fields, scaled units) and reads and
writes payloads exactly as pymavlink packs and unpacks them."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.link import dialect
from coopnav_mav.link.dialect import DialectError
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.layouts import FIELDS, Layouts

M = dialect.load()
LAYOUTS = Layouts(M)
_INTS = {"uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
         "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1),
         "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**63), "int64_t": (-(2**62), 2**62)}  # fmt: skip


def _random_message(cls, draw):
    """A pymavlink message of ``cls`` with every field drawn (floats exact at their width)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        if kind == "char":
            args.append(b"")
            continue
        if kind in ("float", "double"):
            gen = st.floats(-1e6, 1e6, width=32 if kind == "float" else 64)
        else:
            gen = st.integers(*_INTS[kind])
        n = lengths[name]
        args.append([draw(gen) for _ in range(n)] if n else draw(gen))
    return cls(*args)


def _zero(v):
    return [0] * len(v) if isinstance(v, list) else type(v)()


@settings(max_examples=40, deadline=None)
@given(data=st.data(), name=st.sampled_from(sorted(FIELDS)))
def test_read_gives_the_named_fields_and_write_packs_them(data, name):
    lay = getattr(LAYOUTS, name)
    cls = M.mavlink_map[lay.msgid]
    msg = _random_message(cls, data.draw)
    buf = msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))
    payload = bytes(buf[10 : 10 + buf[1]])  # MAVLink 2: trailing zeros already cut
    expected = []
    for f in lay.names:
        v = getattr(msg, f)
        expected.extend(v if isinstance(v, list) else [v])
    got = lay.read(payload)
    assert list(got) == expected
    # written back: the named fields survive, the others are zero
    msgid, crc, out = lay.write(got)
    assert (msgid, crc) == (cls.id, cls.crc_extra)
    back = M.MAVLink(None).decode(bytearray(FrameBuilder(1, 1).build(msgid, crc, out)))
    for f in cls.fieldnames:
        v = getattr(msg, f)
        assert getattr(back, f) == (v if f in lay.names else _zero(v)), f


def test_every_layout_resolves_in_the_dialect():
    assert {lay.name for lay in LAYOUTS.by_id.values()} == set(FIELDS)
    assert LAYOUTS.GPS_RAW_INT.units["lat"] == "degE7"
    assert LAYOUTS.HIL_SENSOR.units == {"time_usec": "us"}


@pytest.mark.parametrize(
    ("spec", "what"),
    [
        ("time_usec lat[degE7]", "says unit 'none'"),  # a scaled field without its unit
        ("time_usec[us] lat[mm]", "the dialect 'degE7'"),  # the wrong scale
        ("time_usec[us] eph[cdeg]", "the dialect 'none'"),  # a scale the field lacks
        ("time_usec[us] latitude", "no field"),
    ],
)
def test_a_table_that_disagrees_with_the_dialect_is_refused(spec, what):
    with pytest.raises(DialectError, match=what):
        Layouts(M, {"GPS_RAW_INT": spec})
