"""Every command line's ``--help`` is whole: each option says what it does and, where it
has a default, shows it; the words are the users' (no issue numbers, no reST markup).

Walks the parsers themselves (coopnav and its subcommands run, demo, sky, solve, replay,
experiment and each experiment; coopnav-sim and its generate), then runs each ``--help``
as a user would and reads its text."""

from __future__ import annotations

import argparse
import re

import pytest

from coopnav_mav import cli
from coopnav_mav.core.enums import PLANNER_STRATEGIES, UGV_ROLES
from coopnav_tools import experiment, replay
from sitl_sim import cli as sim_cli
from sitl_sim import generate, mavsim

SKIP = (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)
NO_DEFAULT = (None, False, [], argparse.SUPPRESS)


def _experiments() -> argparse.ArgumentParser:
    ap = cli.OneLineParser(prog="coopnav")
    experiment.register(ap.add_subparsers(dest="command", parser_class=cli.OneLineParser))
    return ap._subparsers._group_actions[0].choices["experiment"]


def parsers() -> dict[str, argparse.ArgumentParser]:
    """Every leaf and branch parser a user can ask ``--help`` of, by its command line."""
    top = cli.build_parser()
    out = {"coopnav": top}
    subs = top._subparsers._group_actions[0].choices
    for name in ("run", "demo", "sky", "solve"):
        out[f"coopnav {name}"] = subs[name]
    out["coopnav replay"] = replay.build_parser()
    exp = _experiments()
    out["coopnav experiment"] = exp
    for name, p in exp._subparsers._group_actions[0].choices.items():
        out[f"coopnav experiment {name}"] = p
    out["coopnav-sim"] = mavsim.build_parser()
    out["coopnav-sim generate"] = generate.build_parser()
    return out


PARSERS = parsers()


def options(p: argparse.ArgumentParser):
    return [a for a in p._actions if not isinstance(a, SKIP)]


def default_text(d) -> list[str]:
    """How a default may be written in a help text."""
    if isinstance(d, float):
        return [f"{d:g}", f"{d}"]
    if isinstance(d, tuple | list):
        return [",".join(map(str, d)), " ".join(map(str, d))]
    return [str(d)]


@pytest.mark.parametrize("command", list(PARSERS))
def test_every_option_has_help_and_its_default(command):
    bad = []
    for a in options(PARSERS[command]):
        name = a.option_strings[0] if a.option_strings else a.dest
        if not a.help or a.help == argparse.SUPPRESS:
            bad.append(f"{name}: no help")
            continue
        if a.option_strings and not a.required and a.default not in NO_DEFAULT:
            if "default" not in a.help or not any(t in a.help for t in default_text(a.default)):
                bad.append(f"{name}: default {a.default!r} not shown in {a.help!r}")
    assert not bad, f"{command}: " + "; ".join(bad)


@pytest.mark.parametrize("command", list(PARSERS))
def test_help_speaks_to_users(command):
    text = PARSERS[command].format_help()
    assert not re.search(r"issue #?\d", text, re.I), text
    assert "``" not in text, text
    assert "n/a" not in text


def test_one_vocabulary_for_the_ugv_and_its_planner():
    for command in ("coopnav run", "coopnav demo", "coopnav replay"):
        acts = {a.dest: a for a in options(PARSERS[command])}
        assert tuple(acts["ugv_role"].choices) == UGV_ROLES
        assert tuple(acts["strategy"].choices) == PLANNER_STRATEGIES
    demo = {a.dest: a for a in options(PARSERS["coopnav demo"])}
    assert "config" in demo and "ugv_backend" in demo  # its --strategy help names the file
    table = {a.dest: a for a in options(PARSERS["coopnav experiment table"])}
    assert "absent,parked,greedy,regional,feasible" in table["strategies"].help


def _help_of(main, words, capsys) -> str:
    """``--help`` through a program's own entry point: argparse's exit, or (coopnav-sim,
    which reports its parser's exit) the status it returns."""
    try:
        code = main([*words, "--help"])
    except SystemExit as exc:
        code = exc.code
    assert code in (0, None)
    return capsys.readouterr().out


@pytest.mark.parametrize("command", list(PARSERS))
def test_help_runs_as_a_user_types_it(command, capsys):
    words = command.split()
    main = sim_cli.main if words[0] == "coopnav-sim" else cli.main
    out = _help_of(main, words[1:], capsys)
    assert out.startswith("usage: " + command), out[:200]
    for a in options(PARSERS[command]):
        for flag in a.option_strings:
            assert flag in out, (command, flag)


def test_the_top_levels_list_every_subcommand(capsys):
    top = _help_of(cli.main, [], capsys)
    for name in ("run", "demo", "sky", "solve", "replay", "experiment"):
        assert re.search(rf"^\s+{name}\s", top, re.M), name
    assert "pdop-reduction" in top and "uwb-gain" in top  # every experiment, not Fig. 2 alone
    sim = _help_of(sim_cli.main, [], capsys)
    assert "coopnav-sim generate" in sim.split("options:")[0]
