"""``coopnav experiment uwb-gain`` (issue #10): its JSON on a short run, and the truth
oracles that say where the range's information is lost (``--oracle``): they change only the
runs with UWB, and with the UGV's true position as the anchor the range helps more than
with its report (since the range's sphere is applied exactly, the report's error is much
of what the range loses)."""

from __future__ import annotations

import json

import pytest

from coopnav_mav import cli

pytestmark = pytest.mark.integration


def gain(tmp_path, *flags) -> dict:
    out = tmp_path / f"gain{'_'.join(flags)}.json"
    argv = ["experiment", "uwb-gain", "--seeds", "2", "--duration", "60", "--workers", "1",
            "--json", str(out), *flags]  # fmt: skip
    assert cli.main(argv) == 0
    return json.loads(out.read_text())


def test_the_oracles_change_only_the_runs_with_uwb_and_say_what_the_anchor_costs(tmp_path, capsys):
    ours = gain(tmp_path)
    anchor = gain(tmp_path, "--oracle", "anchor")
    rng = gain(tmp_path, "--oracle", "range")
    assert capsys.readouterr().out.count("a diagnosis from the simulator's truth") == 2
    assert (ours["oracle"], anchor["oracle"], rng["oracle"]) == ("off", "anchor", "range")
    for name in ("building", "urban-canyon"):
        a, b, c = (r["scenarios"][name] for r in (ours, anchor, rng))
        assert a["none"] == b["none"] == c["none"]
        assert set(a) == {"none", "uwb", "common_epochs", "ratio", "deferred_share", "per_run"}
        assert a["uwb"]["uwb_used"] == a["uwb"]["uwb_total"] == 120
        assert a["deferred_share"] == 0.0
        assert c["uwb"]["rms_3d_m"] != a["uwb"]["rms_3d_m"]
        # the UGV's true position as the anchor against its report
        assert b["uwb"]["rms_3d_m"] < a["uwb"]["rms_3d_m"]


def test_a_wrong_oracle_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main(["experiment", "uwb-gain", "--oracle", "truth"])
    assert ex.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--oracle" in err[0], err
