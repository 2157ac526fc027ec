"""The report's figures: every PNG written, non-empty, of the stated size; figures without
data are skipped with the reason; several runs on one figure."""

from __future__ import annotations

import json
import re
import struct
from dataclasses import replace

import numpy as np
import pytest

from coopnav_mav.core.runrecord import SUMMARY_KEYS, run_summary
from coopnav_tools import report
from coopnav_tools.logread import TlogReader
from coopnav_tools.outputs import OutputError
from coopnav_tools.replay import recorded_run

from replaykit import write_world_tlog

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path) -> tuple[int, int]:
    raw = path.read_bytes()
    assert raw[:8] == PNG_MAGIC and raw[12:16] == b"IHDR"
    return struct.unpack(">II", raw[16:24])


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "own.tlog"
    w = write_world_tlog(path, seconds=25.0)
    return recorded_run(TlogReader(path), frame=w.frame, mask=w.mask).record


def test_every_figure_is_a_png_of_the_stated_size(record, tmp_path):
    files = report.write_report(record, str(tmp_path / "rep"), summary=run_summary(record))
    assert files.skipped == {}
    names = sorted(p.rsplit("/", 1)[-1] for p in files.written)
    assert names == sorted([*report.FIGURES, "summary.json"])
    for name in report.FIGURES:
        p = tmp_path / "rep" / name
        assert p.stat().st_size > 10_000, name  # drawn, not blank
        assert _png_size(p) == report.SIZE_PX, name
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert tuple(s) == SUMMARY_KEYS


def test_size_is_honoured_and_figures_differ(record, tmp_path):
    sizes = {}
    for name, plot in report.FIGURES.items():
        p = tmp_path / name
        plot(record, str(p), size_px=(640, 480))
        assert _png_size(p) == (640, 480)
        sizes[name] = p.read_bytes()
    assert len(set(sizes.values())) == len(sizes)


def test_several_runs_on_one_figure(record, tmp_path):
    other = replace(record, pdop_aug=record.pdop_aug * 0.8, strategy="regional")
    runs = [("greedy", record), ("regional", other)]
    for name in ("pdop.png", "ugv_path.png", "error_enu.png", "uwb.png"):
        report.FIGURES[name](runs, str(tmp_path / name))
        assert _png_size(tmp_path / name) == report.SIZE_PX


def test_figures_without_data_are_skipped_with_the_reason(record, tmp_path):
    nan3 = np.full_like(record.truth_pos_enu_m, np.nan)
    bare = replace(
        record,
        truth_pos_enu_m=nan3,
        ugv_pos_enu_m=nan3,
        uwb_residual_m=np.full(record.n_epochs, np.nan),
        sat_el_rad=np.full_like(record.sat_el_rad, np.nan),
    )
    files = report.write_report(bare, str(tmp_path / "bare"))
    assert [p.rsplit("/", 1)[-1] for p in files.written] == ["pdop.png"]
    assert "COOPNAV_TRUTH" in files.skipped["error_enu.png"]
    assert "UGV" in files.skipped["ugv_path.png"]
    assert "UWB" in files.skipped["uwb.png"] and "satellite" in files.skipped["sky.png"]
    with pytest.raises(report.NoData):
        report.plot_pdop([], str(tmp_path / "none.png"))


def test_an_unwritable_report_directory_is_one_line(record, tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="cannot create"):
        report.write_report(record, str(tmp_path / "file" / "sub"))


def test_robust_axes_keep_a_wild_value_from_setting_the_scale():
    # a first epoch's PDOP near 3000 among 240 epochs of 3.5-4.5 (the demo's)
    x = np.r_[2990.0, np.linspace(3.5, 4.5, 239)]
    lo, hi = report.robust_range(x, (1.0, 99.0), pad=0.1)
    assert 3.3 < lo < 3.5 and 4.5 < hi < 4.7  # the 2990 is left to the edge marks
    assert report.robust_range(np.array([np.nan, np.inf])) == (0.0, 1.0)
    assert report.robust_range(np.array([5.0, 5.0]), pad=0.5) == (2.5, 7.5)


def test_no_fix_spans_are_the_stretches_of_infinite_pdop():
    t = np.arange(10.0)
    p = np.array([np.inf, np.inf, 3, 3, np.inf, 3, 3, 3, np.inf, np.inf])
    assert report.no_fix_spans(t, p) == [(-0.5, 1.5), (3.5, 4.5), (7.5, 9.5)]
    assert report.no_fix_spans(t, np.full(10, 3.0)) == []


def test_the_figures_say_what_they_show(record, tmp_path, monkeypatch):
    """Rounded legends, the no-fix share, the first solution marked, the mask named."""
    from matplotlib.figure import Figure

    seen: dict[str, list[str]] = {}

    def legends(fig: Figure) -> list[str]:
        return [t.get_text() for ax in fig.axes if ax.get_legend()
                for t in ax.get_legend().get_texts()]  # fmt: skip

    real = report._save

    def keep(fig, path):
        seen[path.rsplit("/", 1)[-1]] = legends(fig) + [ax.get_title() for ax in fig.axes]
        real(fig, path)

    no_fix = replace(record, pdop_gnss=np.where(np.arange(record.n_epochs) < 5, np.inf, 6.0))
    monkeypatch.setattr(report, "_save", keep)  # reads each figure, then saves it
    report.write_report(no_fix, str(tmp_path))
    assert any("keep-out at the end, 70 m" in s for s in seen["ugv_path.png"])
    assert any(s.startswith("first solution") and "1σ" in s for s in seen["ugv_path.png"])
    assert "GNSS alone: no fix" in seen["pdop.png"]
    assert any("no fix on 20 % of epochs" in s for s in seen["pdop.png"])
    assert any("(mask: building)" in s for s in seen["sky.png"])
    assert not any(re.search(r"\d\.\d{4,}", s) for v in seen.values() for s in v)
