"""docs/results.md and the README's table from the experiments' JSON: the intervals against
their closed forms, the page and the README from a small results folder, the repository's
own pages the generator's output, and a bad folder refused in one line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from coopnav_tools import experiment, results_md

from testkit import REPO


def test_the_median_interval_is_the_textbook_order_statistics():
    # n = 100: the 95 % distribution-free interval of the median is x_(40) .. x_(61)
    x = np.arange(1.0, 101.0)
    med, lo, hi, n = results_md.median_ci(np.random.default_rng(3).permutation(x))
    assert (med, lo, hi, n) == (50.5, 40.0, 61.0, 100)
    # too few samples for 95 %: the median alone
    assert math.isnan(results_md.median_ci([1.0, 2.0, 3.0, 4.0, 5.0])[1])


def test_the_mean_interval_of_many_gaussian_runs_is_students():
    x = np.random.default_rng(7).normal(10.0, 2.0, 400)
    m, lo, hi, n = results_md.mean_ci(x)
    half = stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n)
    assert m == pytest.approx(x.mean(), rel=1e-12)
    assert lo == pytest.approx(m - half, abs=0.05 * half) and hi == pytest.approx(
        m + half, abs=0.05 * half
    )
    assert results_md.mean_ci(x) == (m, lo, hi, n)  # seeded: the same page every time


def test_an_rms_interval_stays_within_the_runs_and_skips_missing_ones():
    runs = [4.8, 27.4, 20.4, 18.9, 17.3, 14.4, 8.4, 9.1, 10.6, 58.5, None, float("nan")]
    m, lo, hi, n = results_md.mean_ci(runs)
    assert n == 10 and 4.8 <= lo < m < hi <= 58.5  # a t interval would go below 8 here
    assert results_md.fmt_ci((m, lo, hi, n)) == f"{m:.2f} [{lo:.2f}, {hi:.2f}]"
    assert results_md.fmt_ci(results_md.mean_ci([])) == "no value"
    assert results_md.fmt_ci(results_md.mean_ci([3.0])) == "3.00"


def _table(constellation: str, scenario: str, rows: dict[str, list[float]]) -> dict:
    return {"constellation": constellation, "scenario": scenario, "runs": 3, "duration_s": 60.0,
            "strategies": {name: {"rms_e_m": 1.0, "rms_n_m": 1.0, "rms_v_m": 1.0,
                                  "rms_3d_m": float(np.mean(v)), "median_3d_m": 1.5,
                                  "uwb_used": 9, "pdop_gnss_median": 3.0, "pdop_aug_median": 2.0,
                                  "per_run": [{"rms_e_m": 1.0, "rms_n_m": 1.0, "rms_v_m": 1.0,
                                               "rms_3d_m": r} for r in v]}
                           for name, v in rows.items()}}  # fmt: skip


@pytest.fixture
def out(tmp_path):
    res = tmp_path / "docs" / "results"
    res.mkdir(parents=True)
    rows = {"none": [30.0, 20.0, 10.0], "parked": [9.0, 6.0, 3.0], "feasible": [4.0, 2.0, 3.0]}
    for sc in ("building", "urban-canyon"):
        (res / f"table_gps_{sc}.json").write_text(json.dumps(_table("gps", sc, rows)))
    return tmp_path


def test_the_page_and_the_readme_table_come_from_the_json(out, capsys):
    readme = out / "README.md"
    readme.write_text(
        f"# x\n\nbefore\n{results_md.README_BEGIN}\nold\n{results_md.README_END}\nafter\n"
    )
    assert experiment.main(["all", "--out", str(out / "docs"), "--from-json"]) == 0
    page = (out / "docs" / "results.md").read_text()
    assert "### GPS, building" in page and "### GPS, urban canyon" in page
    assert "| `absent` | absent |" in page  # a file's older row name in the house's words
    text = readme.read_text()
    assert text.startswith("# x\n\nbefore\n") and text.endswith("\nafter\n") and "old" not in text
    want = results_md.fmt_ci(results_md.mean_ci([9.0, 6.0, 3.0]))
    assert f"| `parked` | {want} | {want} |" in text
    assert "wrote" in capsys.readouterr().out
    # once more: nothing changes (the intervals are seeded)
    assert experiment.main(["all", "--out", str(out / "docs"), "--from-json"]) == 0
    assert readme.read_text() == text and (out / "docs" / "results.md").read_text() == page


def test_a_missing_or_bad_results_folder_is_one_line_and_exit_2(tmp_path, capsys):
    assert experiment.main(["all", "--out", str(tmp_path), "--from-json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no results folder" in err and "\n" not in err
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "table_gps_building.json").write_text('{"constellation": "gps"}')
    assert experiment.main(["all", "--out", str(tmp_path), "--from-json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "not the JSON an experiment writes" in err and "\n" not in err


def test_the_repositorys_pages_are_the_generators_output_of_docs_results():
    docs = str(REPO / "docs")
    assert (REPO / "docs" / "results.md").read_text() == results_md.render(docs)
    readme = (REPO / "README.md").read_text()
    assert results_md.readme_table(docs) in readme
    assert len(readme.splitlines()) <= 150
