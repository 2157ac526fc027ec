"""The coopnav dialect: generated outside pymavlink, MAVLink 2, ids nobody else uses."""

from __future__ import annotations

import importlib.util
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from coopnav_mav.core import enums
from coopnav_mav.core.planner import PLANNER_STRATEGIES
from coopnav_mav.link import dialect
from coopnav_mav.link.convert import ObsFlags, PlannerFlags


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


def test_one_module_per_process_so_codecs_share_message_classes():
    from coopnav_mav.link.codec import Codec

    assert dialect.load() is dialect.load()
    assert Codec().m is Codec().m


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


# ------------------------------------------------------------------ shared enumerations
def _xml_enums(path: Path) -> dict[str, dict[str, int]]:
    """``{enum name: {entry name: value}}`` of one XML file."""
    root = ET.parse(path).getroot()
    return {
        e.get("name"): {x.get("name"): int(x.get("value")) for x in e.iter("entry")}
        for e in root.iter("enum")
    }


def _indexed(prefix: str, names: tuple[str, ...]) -> dict[str, int]:
    return {f"{prefix}_{n.upper()}": i for i, n in enumerate(names)}


def _flags(prefix: str, flag) -> dict[str, int]:
    return {f"{prefix}_{f.name}": int(f.value) for f in flag}


PYTHON_ENUMS = {
    "COOPNAV_RECEIVER": _indexed("COOPNAV_RECEIVER", enums.VEHICLES),
    "COOPNAV_PLANNER_STRATEGY": _indexed("COOPNAV_PLANNER_STRATEGY", enums.STRATEGIES),
    "COOPNAV_EPOCH_ACTION": _indexed("COOPNAV_EPOCH_ACTION", enums.EPOCH_ACTIONS),
    "COOPNAV_SIM_CLOCK": _indexed("COOPNAV_SIM_CLOCK", enums.SIM_CLOCKS),
    "COOPNAV_SIM_STATE": _indexed("COOPNAV_SIM_STATE", enums.SIM_STATES),
    "COOPNAV_FIX_STATE": _indexed("COOPNAV_FIX_STATE", enums.FIX_STATES),
    "COOPNAV_NAV_HEALTH": _flags("COOPNAV_NAV_HEALTH", enums.NavHealth),
    "COOPNAV_OBS_FLAGS": _flags("COOPNAV_OBS_FLAGS", ObsFlags),
    "COOPNAV_PLANNER_FLAGS": _flags("COOPNAV_PLANNER_FLAGS", PlannerFlags),
}
"""Each COOPNAV_* enum of the dialect and the one Python list or flag type it mirrors."""


@pytest.mark.parametrize("name", sorted(PYTHON_ENUMS))
def test_dialect_enum_matches_its_python_list(name):
    assert _xml_enums(dialect.XML_PATH)[name] == PYTHON_ENUMS[name]


def test_every_dialect_enum_has_its_python_list():
    # COOPNAV_GNSS_SYSTEM is checked by its RINEX letters below
    assert set(_xml_enums(dialect.XML_PATH)) == set(PYTHON_ENUMS) | {"COOPNAV_GNSS_SYSTEM"}


def test_gnss_system_values_follow_the_core_letters():
    """Each entry's description names its RINEX letter, "GPS (G)."."""
    root = ET.parse(dialect.XML_PATH).getroot()
    (enum,) = [e for e in root.iter("enum") if e.get("name") == "COOPNAV_GNSS_SYSTEM"]
    letters = {}
    for x in enum.iter("entry"):
        m = re.search(r"\((\w)\)", x.find("description").text)
        letters[m[1]] = int(x.get("value"))
    assert letters == {c: i for i, c in enumerate(enums.SYSTEMS)}


def test_ugv_modes_are_ardupilot_rover_modes():
    rover = _xml_enums(dialect.pymavlink_xml_dir() / "ardupilotmega.xml")["ROVER_MODE"]
    assert {f"ROVER_MODE_{k}": v for k, v in enums.UGV_MODES.items()}.items() <= rover.items()
    assert dict(enums.UGV_MODE_NAMES) == {v: k for k, v in enums.UGV_MODES.items()}


def test_one_strategy_list_for_planner_codec_and_dialect():
    m = dialect.load()
    assert PLANNER_STRATEGIES == enums.STRATEGIES[1:]
    assert enums.STRATEGIES == ("none", "greedy", "regional", "feasible")  # wire order
    assert m.COOPNAV_PLANNER_STRATEGY_FEASIBLE == 3
