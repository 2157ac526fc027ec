"""``coopnav run`` / ``coopnav demo``: a user's mistake is one line on stderr and exit
status 2, never a traceback (checked before any socket is opened)."""

from __future__ import annotations

import pytest

from coopnav_mav.cli import main

OK_LINKS = ["--uav", "udpin:127.0.0.1:14550", "--ugv", "udpin:127.0.0.1:14551"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--uav", "udpin:nowhere", "--ugv", "udpin:127.0.0.1:1"], "bad connection string"),
        (["--uav", "carrier-pigeon:1:2", "--ugv", "udpin:127.0.0.1:1"], "bad connection string"),
        ([*OK_LINKS, "--config", "/nonexistent/c.toml"], "config file not found"),
        ([*OK_LINKS, "--signing-key", "zz"], "signing key"),
        ([*OK_LINKS, "--summary-json", "/nonexistent/dir/s.json"], "no such directory"),
        ([*OK_LINKS, "--tlog", "/"], "is a directory"),
        ([*OK_LINKS, "--config", "/tmp"], "/tmp: a directory, not a config file"),
        ([*OK_LINKS, "--summary-json", "/proc/s.json"], "cannot write /proc/s.json"),
        ([*OK_LINKS, "--export", "/proc/nope"], "cannot write into /proc/nope"),
    ],
)
def test_run_user_mistakes_are_one_line_exit_2(capsys, argv, match):
    assert main(["run", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coopnav run: error: ") and match in err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--config", "/nonexistent/c.toml"], "config file not found"),
        (["--summary-json", "/proc/s.json"], "cannot write /proc/s.json"),
        (["--tlog", "/nonexistent/dir/t.tlog"], "no such directory"),
        (["--export", "/proc/nope"], "cannot write into /proc/nope"),
    ],
)
def test_demo_checks_its_files_before_it_starts_anything(capsys, argv, match):
    assert main(["demo", "--headless", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coopnav demo: error: ") and match in err and err.count("\n") == 1


def test_bad_config_key(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text("[planner]\nstrategy = 'feasible'\nspeed = 3\n")
    assert main(["run", *OK_LINKS, "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert "unknown key(s) speed in [planner]" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["run", *OK_LINKS, "--duration", "-3"],
        ["run", *OK_LINKS, "--strategy", "best"],
        ["run", "--uav", "udpin:127.0.0.1:1"],
        ["demo", "--speed", "0"],
        ["demo", "--clock", "sundial"],
        ["run", *OK_LINKS, "--bogus"],
    ],
)
def test_bad_flags(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err


def test_help_lists_run_and_demo(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert " run " in out and " demo " in out


def test_the_config_is_found_on_its_search_path(tmp_path, monkeypatch):
    from coopnav_mav.app import cli

    given, env, system = (tmp_path / n for n in ("given.toml", "env.toml", "system.toml"))
    for p in (given, env, system):
        p.write_text("keepout_sigma_k = 2.0\n")
    monkeypatch.setattr(cli, "SYSTEM_CONFIG", str(system))
    monkeypatch.setenv("COOPNAV_CONFIG", str(env))
    assert cli.config_path(str(given)) == str(given)  # --config first
    assert cli.config_path(None) == str(env)  # then $COOPNAV_CONFIG
    monkeypatch.delenv("COOPNAV_CONFIG")
    assert cli.config_path(None) == str(system)  # then /etc/coopnav/coopnav.toml
    system.unlink()
    assert cli.config_path(None) is None  # then the defaults


def test_a_config_named_by_the_environment_must_exist(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COOPNAV_CONFIG", str(tmp_path / "missing.toml"))
    assert main(["run", *OK_LINKS]) == 2
    err = capsys.readouterr().err
    assert "$COOPNAV_CONFIG names" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--output", "none", "--output", "odometry"], "cannot be combined"),
        (["--output-rate", "0"], "must be"),
    ],
)
def test_bad_outputs_are_one_line_exit_2(capsys, argv, match):
    try:
        code = main(["run", *OK_LINKS, *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
