"""Our own tlogs for the replay tests, written in-process from the simulated world.

:func:`write_world_tlog` steps :class:`sitl_sim.world.World` and records every event as
the simulator's MAVLink endpoints send it (UAV system 1, UGV system 2, each with a
SYSTEM_TIME first, through our codec and framer into a :class:`TlogWriter`), plus, at each
GNSS epoch, what a companion (system 1, component 191) would have sent: a NavSolution at
the UAV's truth plus ``OFFSET_ENU_M`` with a fixed covariance, a PlannerStatus and a
UgvGoto one metre east of the UGV (applied to the world, so the UGV moves).  The expected
numbers are therefore known in closed form: RMS error = ``|OFFSET_ENU_M|`` per axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.types import (
    GnssEpoch,
    NavSolution,
    PlannerStatus,
    StandaloneFix,
    Truth,
    UgvGoto,
    VehicleState,
)
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.convert import unix_us_from_gps
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.tlog import TlogWriter

OFFSET_ENU_M = np.array([1.0, -2.0, 3.0])
COV_ENU_M2 = np.diag([0.25, 0.25, 1.0])
PDOP_GNSS, PDOP_AUG = 6.0, 2.5
KEEPOUT_M = 70.0


def _vehicle_of(ev) -> str:
    if isinstance(ev, GnssEpoch | StandaloneFix):
        return ev.vehicle
    if isinstance(ev, Truth | VehicleState):
        return ev.vehicle
    return "uav"


def write_world_tlog(
    path: Path, seconds: float = 20.0, scenario: str = "building", seed: int = 1,
    solutions: bool = True, wall_speed: float = 1.0, announce: bool = False,
):  # fmt: skip
    """Write the tlog; returns the world (its frame and mask are the run's).

    ``wall_speed``: the records are stamped as a recorder running that many times faster
    than the data would stamp them (a lockstep run's tlog); ``announce``: the simulator's
    STATUSTEXT naming the scenario and seed comes first on the UAV's link."""
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    w = World(load_scenario(scenario, seed=seed))
    w.set_ugv_mode("GUIDED", True)
    t0 = w.t_gps_s
    codecs = {v: Codec(boot_t_gps_s=t0) for v in ("uav", "ugv")}
    builders = {
        "uav": FrameBuilder(1, 1),
        "ugv": FrameBuilder(2, 1),
        "companion": FrameBuilder(1, 191),
    }
    companion = Codec(boot_t_gps_s=t0)
    truth = None
    seq = -1
    with TlogWriter(path) as log:

        def stamp(t: float) -> int:
            return unix_us_from_gps(t0 + (t - t0) / wall_speed)

        def send(who: str, codec: Codec, item, t: float) -> None:
            for part in codec.encode(item):
                log.write(builders[who].build(*part), t_unix_us=stamp(t))

        for who in ("uav", "ugv"):
            m = codecs[who].m
            msg = m.MAVLink_system_time_message(unix_us_from_gps(t0), 0)
            log.write(builders[who].build(*codecs[who].encode_message(msg)), stamp(t0))
        if announce:
            m = codecs["uav"].m
            text = f"coopnav-sim: scenario {scenario} seed {seed}".encode()
            msg = m.MAVLink_statustext_message(6, text)
            log.write(builders["uav"].build(*codecs["uav"].encode_message(msg)), stamp(t0))
        for ev in w.events(seconds):
            who = _vehicle_of(ev)
            send(who, codecs[who], ev, ev.t_gps_s)
            if isinstance(ev, Truth) and ev.vehicle == "uav":
                truth = ev
            if isinstance(ev, GnssEpoch) and ev.vehicle == "uav":
                seq = ev.epoch_seq
            if solutions and isinstance(ev, VehicleState) and truth is not None:
                t = ev.t_gps_s
                pos = truth.pos_ecef_m + w.frame.vec_enu2ecef(OFFSET_ENU_M)
                sol = NavSolution(
                    t, seq, pos, truth.vel_ecef_mps, COV_ENU_M2, pdop_gnss=PDOP_GNSS,
                    pdop_aug=PDOP_AUG, num_sats_used=4, uwb_residual_m=0.02,
                    uwb_test_ratio=0.1, health=NavHealth.INITIALISED | NavHealth.UWB_USED,
                )  # fmt: skip
                target = w.frame.enu2ecef(w.frame.ecef2enu(ev.pos_ecef_m) + (1.0, 0.0, 0.0))
                goto = UgvGoto(t, target, seq)
                w.command(goto)
                send("companion", companion, sol, t)
                send("companion", companion, PlannerStatus(t, seq, "greedy", target, KEEPOUT_M), t)
                send("companion", companion, goto, t)
    return w
