"""The tools' JSON writer: strict JSON (a run without a solution writes null, not NaN),
numpy values as plain numbers, and never half a file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from coopnav_mav.cliutil import check_dir_writable, json_safe
from coopnav_tools.outputs import OutputError, write_json


def test_non_finite_values_become_null_and_numpy_plain(tmp_path):
    payload = {"rms_3d_m": math.nan, "ratio": np.float64(0.5), "per_run": [
        {"rms": np.array([1.0, np.inf, -np.inf])}, (np.int64(3), math.nan)]}  # fmt: skip
    path = tmp_path / "r.json"
    write_json(str(path), payload)
    assert json.loads(path.read_text()) == {
        "rms_3d_m": None, "ratio": 0.5, "per_run": [{"rms": [1.0, None, None]}, [3, None]],
    }  # fmt: skip
    assert json_safe({"a": [1, "x", None, True]}) == {"a": [1, "x", None, True]}


def test_a_failed_write_leaves_no_file(tmp_path):
    path = tmp_path / "r.json"
    with pytest.raises(TypeError):  # not JSON at all: the caller's bug, not a half file
        write_json(str(path), {"x": object()})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OutputError, match="cannot write"):
        write_json(str(tmp_path / "no" / "r.json"), {"x": 1})


def test_an_output_directory_is_made_only_inside_one_that_exists(tmp_path):
    check_dir_writable(str(tmp_path / "new"))  # its parent exists: made, and writable
    assert (tmp_path / "new").is_dir()
    check_dir_writable(str(tmp_path / "new"))  # there already: fine
    with pytest.raises(OutputError, match="no such directory"):
        check_dir_writable(str(tmp_path / "missing" / "x"))
    assert not (tmp_path / "missing").exists()  # nothing made up on the way (even as root)
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="not a directory"):
        check_dir_writable(str(tmp_path / "file"))
