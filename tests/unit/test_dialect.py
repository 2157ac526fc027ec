"""The coopnav dialect: generated outside pymavlink, MAVLink 2, ids nobody else uses."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from coopnav_mav.link import dialect


def _shipped_xmls() -> list[Path]:
    root = Path(next(iter(importlib.util.find_spec("pymavlink").submodule_search_locations)))
    files = sorted(root.rglob("*.xml"))
    assert len(files) > 20, "pymavlink ships its message definitions"
    return files


def test_our_ids_are_mavlink2_and_in_our_range():
    ids = dialect.message_ids(dialect.XML_PATH)
    assert len(ids) >= 7
    for msgid, name in ids.items():
        assert msgid in dialect.ID_RANGE, name
        assert msgid > 255, f"{name} must be a MAVLink 2 id"


def test_no_shipped_dialect_uses_our_id_range():
    used: dict[int, str] = {}
    for xml in _shipped_xmls():
        for msgid, name in dialect.message_ids(xml).items():
            used[msgid] = f"{xml.parent.name}/{xml.name}:{name}"
    assert 42000 in used and 42001 in used, "the scan sees the ids other dialects take"
    clash = {i: used[i] for i in dialect.ID_RANGE if i in used}
    assert not clash, clash


def test_loaded_module_has_our_messages_and_ranging_beacon():
    m = dialect.load()
    assert m.WIRE_PROTOCOL_VERSION == "2.0"
    assert m.MAVLINK_MSG_ID_RANGING_BEACON == 513
    for msgid, name in dialect.message_ids(dialect.XML_PATH).items():
        assert m.mavlink_map[msgid].msgname == name
    # common messages keep their CRC_EXTRA (checked against the installed common dialect)
    from pymavlink.dialects.v20 import common

    for name in ("HEARTBEAT", "GPS_RAW_INT", "HIL_SENSOR", "COMMAND_LONG", "COMMAND_INT"):
        mid = getattr(common, f"MAVLINK_MSG_ID_{name}")
        assert m.mavlink_map[mid].crc_extra == common.mavlink_map[mid].crc_extra


def test_generated_into_cache_keyed_by_xml_and_not_into_pymavlink():
    path = dialect.generated_path()
    assert path.is_file()
    assert path.parent.name == dialect.cache_key()
    assert dialect.pymavlink_xml_dir() not in path.parents
    assert not (dialect.pymavlink_xml_dir() / "coopnav.py").exists()
    assert dialect.load().__file__ == str(path)


def test_cache_key_follows_the_xml_content(tmp_path):
    copy = tmp_path / "coopnav.xml"
    shutil.copyfile(dialect.XML_PATH, copy)
    assert dialect.cache_key(copy) == dialect.cache_key()
    copy.write_text(copy.read_text().replace("Lock and slip flags.", "Lock/slip flags."))
    assert dialect.cache_key(copy) != dialect.cache_key()


def test_generation_from_a_changed_xml_is_current(tmp_path, monkeypatch):
    """A changed XML is regenerated (new key) and loads with the change."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    copy = tmp_path / "coopnav.xml"
    text = dialect.XML_PATH.read_text()
    extra = (
        '<message id="44499" name="COOPNAV_TEST_EXTRA"><description>t</description>'
        '<field type="uint8_t" name="x">x</field></message>\n  </messages>'
    )
    copy.write_text(text.replace("</messages>", extra))
    mod = dialect.load(copy)
    assert mod.MAVLINK_MSG_ID_COOPNAV_TEST_EXTRA == 44499
    assert Path(mod.__file__).parent.name == dialect.cache_key(copy)
    assert str(tmp_path / "cache") in mod.__file__


def test_bad_xml_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    bad = tmp_path / "coopnav.xml"
    bad.write_text(
        dialect.XML_PATH.read_text().replace(
            'type="double" name="t_gps"', 'type="dbl" name="t_gps"', 1
        )
    )
    with pytest.raises(dialect.DialectError):
        dialect.load(bad)
