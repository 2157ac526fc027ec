"""``--export DIR``: each file read back with its own reader -- the MCAP with mcap's reader
and its protobuf decoder, the ``.pos`` files with RTKLIB's ``pos2kml``, the GeoJSON with
json, the CSV with csv -- against the record it was written from (our own tlog: the
solution is the truth plus a known offset, so the numbers are known in closed form)."""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from coopnav_mav import export
from coopnav_mav.cliutil import UserError
from coopnav_mav.core.frames import ecef2lla
from coopnav_mav.core.gnss_time import datetime_from_gps_s
from coopnav_mav.export.mcapfile import unix_ns
from coopnav_tools.logread import TlogReader
from coopnav_tools.replay import recorded_run

from replaykit import COV_ENU_M2, OFFSET_ENU_M, write_world_tlog


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """(record, export directory, files) of a 20 s flight of our own tlog."""
    d = tmp_path_factory.mktemp("export")
    w = write_world_tlog(d / "own.tlog", seconds=20.0)
    rec = recorded_run(TlogReader(d / "own.tlog"), frame=w.frame, mask=w.mask).record
    files = export.write_export(rec, str(d / "out"))
    return rec, d / "out", files


def _lla_deg(pos_ecef_m):
    lat, lon, h = (np.atleast_1d(np.asarray(v, float)) for v in ecef2lla(pos_ecef_m))
    return np.degrees(lat), np.degrees(lon), h


def test_every_file_is_written(run):
    rec, out, files = run
    names = sorted(p.rsplit("/", 1)[-1] for p in files.written)
    assert names == sorted(["run.mcap", "uav.pos", "ugv.pos", "truth_uav.pos", "truth_ugv.pos",
                            "run.geojson", "run.csv"])  # fmt: skip
    assert files.skipped == {} and rec.n_epochs == 20


def _mcap(path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        protobuf = [(s.name, c.topic, m.log_time, d) for s, c, m, d in
                    reader.iter_decoded_messages(topics=[
                        "/uav/estimate", "/uav/truth", "/ugv/reported", "/ugv/truth", "/map"])]  # fmt: skip
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        js = [(c.topic, m.log_time, json.loads(m.data)) for _s, c, m in
              reader.iter_messages(topics=["/nav/innovations", "/nav/gating", "/planner"])]  # fmt: skip
    return summary, protobuf, js


def test_mcap_holds_foxglove_location_fixes_of_the_estimate_the_ugv_and_the_truth(run):
    rec, out, _ = run
    summary, msgs, _ = _mcap(out / "run.mcap")
    schemas = {s.name for s in summary.schemas.values()}
    assert {"foxglove.LocationFix", "foxglove.SceneUpdate"} <= schemas
    est = [d for name, topic, _t, d in msgs if topic == "/uav/estimate"]
    assert len(est) == rec.n_epochs and all(name == "foxglove.LocationFix"
                                            for name, topic, *_ in msgs if topic != "/map")  # fmt: skip
    lat, lon, h = _lla_deg(rec.pos_ecef_m)
    np.testing.assert_allclose([m.latitude for m in est], lat, rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.longitude for m in est], lon, rtol=0, atol=1e-12)
    np.testing.assert_allclose([m.altitude for m in est], h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.reshape(est[0].position_covariance, (3, 3)), COV_ENU_M2,
                               rtol=0, atol=1e-12)  # fmt: skip
    assert est[0].position_covariance_type == 3  # KNOWN
    truth = [d for _n, topic, _t, d in msgs if topic == "/uav/truth"]
    assert len(truth) == rec.n_epochs
    times = [t for _n, topic, t, _d in msgs if topic == "/uav/estimate"]
    assert times == [unix_ns(t) for t in rec.t_gps_s]
    utc = datetime_from_gps_s(rec.t_gps_s[0], "utc").timestamp()
    assert times[0] == pytest.approx(utc * 1e9, abs=1e3)  # UNIX time, UTC
    assert sum(topic == "/ugv/reported" for _n, topic, _t, _d in msgs) == rec.n_epochs


def test_mcap_holds_the_map_and_the_json_channels(run):
    rec, out, _ = run
    _summary, msgs, js = _mcap(out / "run.mcap")
    scenes = [d for _n, topic, _t, d in msgs if topic == "/map"]
    assert len(scenes) == rec.n_epochs
    ids = {e.id for s in scenes for e in s.entities}
    assert {"uav", "ugv", "target", "keepout", "uav_track", "ugv_track"} <= ids
    uav = next(e for e in scenes[-1].entities if e.id == "uav")
    np.testing.assert_allclose([uav.spheres[0].pose.position.x, uav.spheres[0].pose.position.y],
                               rec.pos_enu_m[-1, :2], rtol=0, atol=1e-9)  # fmt: skip
    by = {topic: [p for tp, _t, p in js if tp == topic] for topic in
          ("/nav/innovations", "/nav/gating", "/planner")}  # fmt: skip
    assert all(len(v) == rec.n_epochs for v in by.values())
    inn = by["/nav/innovations"][-1]
    np.testing.assert_allclose(inn["error_enu_m"], OFFSET_ENU_M, rtol=0, atol=1e-6)
    assert inn["uwb_residual_m"] == pytest.approx(0.02, abs=1e-6)
    assert by["/nav/gating"][0]["uwb"] == "used" and "initialised" in by["/nav/gating"][0]["health"]
    assert all(p["strategy"] == "greedy" and p["keepout_radius_m"] == 70.0 for p in by["/planner"])
    np.testing.assert_allclose([p["target_enu_m"] for p in by["/planner"]],
                               rec.planner_target_enu_m, rtol=0, atol=1e-9)  # fmt: skip
    goto = np.isfinite(rec.ugv_goto_enu_m).all(axis=1)
    assert [p["command"] == "goto" for p in by["/planner"]] == goto.tolist()


@pytest.mark.skipif(shutil.which("pos2kml") is None, reason="RTKLIB's pos2kml is not installed")
@pytest.mark.parametrize("name, what", [("uav.pos", "estimate"), ("truth_uav.pos", "truth"),
                                        ("ugv.pos", "reported"), ("truth_ugv.pos", "truth")])  # fmt: skip
def test_rtklib_reads_the_pos_files(run, tmp_path, name, what):
    rec, out, _ = run
    kml = tmp_path / (name + ".kml")
    r = subprocess.run(["pos2kml", "-tg", "-a", "-o", str(kml), str(out / name)],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    text = kml.read_text()
    when = re.findall(r"<when>([^<]+)</when>", text)
    pts = [tuple(map(float, c.split(","))) for c in
           re.findall(r"<Point>.*?<coordinates>([^<]+)</coordinates>", text, re.S)]  # fmt: skip
    assert len(pts) == len(when) == rec.n_epochs
    src = {"uav.pos": rec.pos_ecef_m, "truth_uav.pos": rec.frame.enu2ecef(rec.truth_pos_enu_m),
           "ugv.pos": rec.frame.enu2ecef(rec.ugv_pos_enu_m),
           "truth_ugv.pos": rec.frame.enu2ecef(rec.ugv_truth_enu_m)}[name]  # fmt: skip
    lat, lon, h = _lla_deg(src)
    got = np.array(pts)
    # pos2kml prints 9 decimals of degrees; the .pos has 0.1 mm of ECEF
    np.testing.assert_allclose(got[:, 0], lon, rtol=0, atol=2e-9)
    np.testing.assert_allclose(got[:, 1], lat, rtol=0, atol=2e-9)
    np.testing.assert_allclose(got[:, 2], h, rtol=0, atol=1.5e-3)  # -a: ellipsoidal height
    gpst = datetime_from_gps_s(rec.t_gps_s[0])
    assert when[0].startswith(f"{gpst:%Y-%m-%dT%H:%M:%S}")


def test_the_pos_file_carries_the_estimates_sigma(run):
    rec, out, _ = run
    rows = [ln.split() for ln in (out / "uav.pos").read_text().splitlines()
            if not ln.startswith("%")]  # fmt: skip
    assert len(rows) == rec.n_epochs and {r[5] for r in rows} == {"5"}  # Q: single
    sd = np.array([[float(x) for x in r[7:10]] for r in rows])
    # the trace is frame-free: sdx^2 + sdy^2 + sdz^2 = tr(P_enu)
    np.testing.assert_allclose((sd**2).sum(axis=1), np.trace(COV_ENU_M2), rtol=0, atol=2e-3)
    truth = [ln.split() for ln in (out / "truth_uav.pos").read_text().splitlines()
             if not ln.startswith("%")]  # fmt: skip
    assert {r[5] for r in truth} == {"1"} and {r[7] for r in truth} == {"0.0000"}


def test_geojson_holds_the_tracks(run):
    rec, out, _ = run
    doc = json.loads((out / "run.geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    lines = {(f["properties"]["vehicle"], f["properties"]["what"]): f["geometry"]["coordinates"]
             for f in doc["features"] if f["geometry"]["type"] == "LineString"}  # fmt: skip
    assert set(lines) == {("uav", "estimate"), ("uav", "truth"), ("ugv", "reported"),
                          ("ugv", "truth")}  # fmt: skip
    lat, lon, h = _lla_deg(rec.pos_ecef_m)
    c = np.array(lines["uav", "estimate"])
    np.testing.assert_allclose(c[:, 0], lon, rtol=0, atol=1e-8)
    np.testing.assert_allclose(c[:, 1], lat, rtol=0, atol=1e-8)
    np.testing.assert_allclose(c[:, 2], h, rtol=0, atol=1e-3)


def test_csv_has_a_row_per_epoch(run):
    rec, out, _ = run
    with open(out / "run.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == rec.n_epochs
    np.testing.assert_array_equal([float(r["t_gps_s"]) for r in rows], rec.t_gps_s)
    err = np.array([[float(r[k]) for k in ("err_e_m", "err_n_m", "err_u_m")] for r in rows])
    np.testing.assert_allclose(err, np.tile(OFFSET_ENU_M, (rec.n_epochs, 1)), rtol=0, atol=1e-6)
    assert rows[0]["pdop_gnss"] == "6.0" and "uwb_used" in rows[0]["health"]
    assert all(math.isfinite(float(r["sigma_u_m"])) for r in rows)


def test_missing_packages_and_bad_directories_are_one_line_before_work(tmp_path, monkeypatch):
    export.check_export(str(tmp_path / "new"))  # created now, written into later
    assert (tmp_path / "new").is_dir()
    (tmp_path / "afile").write_text("x")
    with pytest.raises(UserError, match="not a directory"):
        export.check_export(str(tmp_path / "afile"))
    monkeypatch.setitem(export.PACKAGES, "coopnav_no_such_module", "no-such-package")
    with pytest.raises(UserError) as exc:
        export.check_export(str(tmp_path / "new"))
    assert str(exc.value) == ("--export needs the no-such-package package: "
                              "pip install 'coopnav[export]'")  # fmt: skip
