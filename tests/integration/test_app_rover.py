"""The companion app and the simulated Rover's boot, refusal and failsafe, through both UGV
backends (pymavlink and MAVSDK 4), with every command counted on the wire (the
simulator's tlog):

* booting in HOLD or MANUAL, disarmed: with ``arm`` the companion switches the UGV to
  GUIDED and arms it once each and steers it; without, it commands nothing, steers
  nothing and says it waits for GUIDED + armed;
* a UGV refusing to arm (its pre-arm check): the refusal's reason is kept, arming is
  retried only after the back-off, nothing is steered;
* the UGV dropping to HOLD mid-run on its GCS failsafe: with ``arm`` GUIDED is restored
  and the last waypoint sent again; without, the companion waits for the operator.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np
import pytest

from coopnav_mav.app.ugvctl import RetryPolicy
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.tlog import iter_tlog

from appkit import UdpProxy, app_thread, sim_args, wait_until
from testkit import sim_child

pytestmark = pytest.mark.integration

BACKENDS = ["pymavlink", "mavsdk"]
LOCKSTEP = ("--scenario", "building", "--seed", "7", "--clock", "lockstep")
SET_MODE, ARM, REPOSITION = 176, 400, 192
MAVSDK_RETRIES = 3  # MavlinkCommandSender::DEFAULT_RETRIES


def _sent(tlog) -> Counter:
    """What the companion sent the simulator: (message, command) counted."""
    c = Codec()
    p = FrameParser(c.crc_extra)
    n: Counter = Counter()
    for _t, raw in iter_tlog(tlog):
        for fr in p.feed(raw):
            msg = c.message(fr) if fr.sysid == 250 else None
            if msg is not None:
                n[(msg.get_type(), getattr(msg, "command", None))] += 1
    return n


def _send_times(tlog, command: int) -> list[float]:
    """When the simulator heard each COMMAND_LONG ``command`` of the companion (s, wall)."""
    c = Codec()
    p = FrameParser(c.crc_extra)
    return [t * 1e-6 for t, raw in iter_tlog(tlog) for fr in p.feed(raw)
            if fr.sysid == 250 and (m := c.message(fr)) is not None
            and m.get_type() == "COMMAND_LONG" and m.command == command]  # fmt: skip


def _statustexts(tlog) -> list[str]:
    c = Codec()
    p = FrameParser(c.crc_extra)
    return [c.message(fr).text for _t, raw in iter_tlog(tlog) for fr in p.feed(raw)
            if fr.sysid == 2 and fr.msgid == 253]  # fmt: skip


def _lockstep_run(tmp_path, backend: str, duration_s: int, *sim_extra: str, **opts):
    tlog = tmp_path / "sim.tlog"
    with app_thread(ugv_backend=backend, **opts) as (app, pu, pg):
        with sim_child(*sim_args(pu, pg, *LOCKSTEP, "--duration", str(duration_s),
                                 "--tlog", str(tlog), *sim_extra)) as proc:  # fmt: skip
            assert wait_until(lambda: app.asm.finished, 90), app.status
            assert proc.wait(timeout=10) == 0
    return app, tlog


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("boot", ["HOLD", "MANUAL"])
def test_a_rover_booting_disarmed_is_switched_to_guided_armed_once_and_steered(
    tmp_path, backend, boot
):
    app, tlog = _lockstep_run(tmp_path, backend, 15, "--set", f"ugv.initial_mode={boot}",
                              arm=True)  # fmt: skip
    sent = _sent(tlog)
    if backend == "pymavlink":
        assert sent[("COMMAND_LONG", ARM)] == 1  # once: no flood, no retry
        assert sent[("COMMAND_LONG", SET_MODE)] == 1
        assert app.sup.commands_sent == {"GUIDED": 1, "arm": 1} and app.sup.acks == 2
    else:  # MAVSDK's goto_location: DO_REPOSITION, after DO_SET_MODE(GUIDED) when not in it
        assert app.sup.commands_sent == {"GUIDED": 1, "arm": 1}  # our requests: once each
        assert sent[("COMMAND_INT", REPOSITION)] >= app.sup.waypoints_sent
        # on the wire MAVSDK may send its DO_SET_MODE again itself, up to its three
        # retransmissions when an ack is late (a loaded machine), never one a loop
        assert 1 <= sent[("COMMAND_LONG", SET_MODE)] <= 1 + MAVSDK_RETRIES
        assert 1 <= sent[("COMMAND_LONG", ARM)] <= 1 + MAVSDK_RETRIES
    assert app.sup.ready and app.sup.counters["refusals"] == 0
    assert app.summary["waypoints_sent"] >= 8 and app.summary["ugv_path_m"] > 5.0
    assert app.status.startswith("the simulator finished")


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_arm_the_companion_waits_for_guided_and_armed_and_commands_nothing(
    tmp_path, backend
):
    app, tlog = _lockstep_run(tmp_path, backend, 12, arm=False)
    sent = _sent(tlog)
    moves = [
        k
        for k in sent
        if k[1] in (SET_MODE, ARM, REPOSITION)
        or k[0] == "SET_MODE"
        or k[0].startswith("SET_POSITION_TARGET")
    ]  # (MAVSDK asks for messages: fine)
    assert moves == [], sent
    assert app.summary["waypoints_sent"] == 0 and app.summary["ugv_path_m"] < 1.0
    assert app.sup.counters["waypoints_deferred"] >= 5
    assert app.sup.wait_reason() == "UGV in HOLD, disarmed: waiting for GUIDED + armed"
    assert app.companion.ugv.mode == "HOLD" and not app.companion.ugv.armed


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_rover_refusing_to_arm_is_not_flooded_and_not_steered(tmp_path, backend):
    reason = "Hardware safety switch"
    t0 = time.monotonic()
    app, tlog = _lockstep_run(tmp_path, backend, 20, "--set", f"ugv.prearm_failure={reason}",
                              arm=True)  # fmt: skip
    wall_s = time.monotonic() - t0
    arms = _sent(tlog)[("COMMAND_LONG", ARM)]
    pol = RetryPolicy()
    # refused at once, each time: backed off 2, 4, 8 s (MAVSDK resends none: it was answered)
    allowed = 1 + sum(1 for k in range(pol.give_up_after - 1) if pol.backoff_s * (2**k) <= wall_s)
    assert 1 <= arms <= allowed, (arms, wall_s)
    assert app.sup.counters["refusals"] == arms
    assert any(t.startswith(f"PreArm: {reason}") for t in _statustexts(tlog))
    assert any(reason in t for t in app.sup.texts)
    assert app.summary["waypoints_sent"] == 0 and app.summary["ugv_path_m"] < 1.0
    assert not app.sup.ready and not app.companion.ugv.armed


def _operator(proxy: UdpProxy, command: int, *params: float) -> None:
    """A ground station (system 255) on the UGV's side of the proxy sends a COMMAND_LONG."""
    c = Codec()
    msg = c.m.MAVLink_command_long_message(2, 1, command, 0, *params, *[0.0] * (7 - len(params)))
    proxy.front.sendto(FrameBuilder(255, 190).build(*c.encode_message(msg)), proxy.vehicle)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("arm", [True, False], ids=["arm", "operator"])
def test_a_rover_dropping_to_hold_on_its_failsafe_mid_run(tmp_path, backend, arm):
    """The GCS failsafe shortened (1 s + 0.5 s without our heartbeats): the UGV link is cut
    for 3 s and the Rover holds.  With ``arm`` the companion restores GUIDED and sends the
    last waypoint again; without, it waits until the operator switches GUIDED back."""
    tlog = tmp_path / "sim.tlog"
    fs = ("--set", "ugv.fs_gcs_timeout_s=1.0", "--set", "ugv.fs_timeout_s=0.5")
    with app_thread(ugv_backend=backend, arm=arm) as (app, pu, pg):
        proxy = UdpProxy(pg)
        try:
            with sim_child(*sim_args(pu, proxy.port, "--scenario", "open-sky", "--seed", "3",
                                     "--duration", "120", "--speed", "2", "--tlog", str(tlog),
                                     *fs)):  # fmt: skip
                assert wait_until(lambda: app.sup.mode is not None, 15)
                if not arm:  # the operator makes it ready
                    _operator(proxy, SET_MODE, 1.0, 15.0)
                    _operator(proxy, ARM, 1.0)
                assert wait_until(lambda: app.sup.waypoints_sent >= 3, 30), app.status
                proxy.cut = True
                assert wait_until(lambda: app.ugv_lost, 5)
                time.sleep(3.0)  # FS_GCS_TIMEOUT 1 s + FS_TIMEOUT 0.5 s, with margin
                proxy.cut = False
                if not arm:  # (with arm it may be GUIDED again before we look)
                    assert wait_until(lambda: app.sup.mode == "HOLD", 5), app.sup.mode
                    time.sleep(1.5)
                    assert app.sup.wait_reason() == "UGV in HOLD: waiting for GUIDED + armed"
                    assert app.sup.counters["mode_restored"] == 0
                    _operator(proxy, SET_MODE, 1.0, 15.0)
                assert wait_until(lambda: app.sup.counters["mode_restored"] >= 1, 10)
                assert wait_until(lambda: app.sup.counters["target_resent"] >= 1, 5)
                p0 = app.companion.ugv.pos_ecef_m
                assert wait_until(
                    lambda: np.linalg.norm(app.companion.ugv.pos_ecef_m - p0) > 1.5, 10
                )  # it drives again
        finally:
            proxy.close()
    assert any("GCS Failsafe" in t for t in _statustexts(tlog))
    assert any("GCS Failsafe Cleared" in t for t in app.sup.texts)  # heard once back
    assert app.counters["ugv_link_lost"] == 1 and app.counters["ugv_link_restored"] == 1
    sent = _sent(tlog)
    if arm and backend == "pymavlink":
        # at boot and after the failsafe; each may go once more a second later when the
        # heartbeat saying it took is late (a loaded machine), never faster
        t_mode = _send_times(tlog, SET_MODE)
        assert 2 <= len(t_mode) <= 4 and np.all(np.diff(t_mode) >= 0.9), t_mode
        assert sent[("COMMAND_LONG", ARM)] == 1  # the failsafe holds it armed
    if not arm:
        assert sent[("COMMAND_LONG", ARM)] == 0
        assert app.sup.commands_sent == {"GUIDED": 0, "arm": 0}
