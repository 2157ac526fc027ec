"""Helpers for the companion app's tests: the app in a thread against a real coopnav-sim
child over UDP, and the same run in-process through the wire's rounding.

* :func:`app_thread` -- :class:`~coopnav_mav.app.runner.CompanionApp` on ``udpin`` ports of
  127.0.0.1, run in a thread (stopped and joined on the way out);
* :func:`sim_args` -- the simulator's command line sending to those ports;
* :class:`LoopLink` / :func:`inprocess_run` -- the simulator's endpoints and codecs with
  no socket: what they send is framed, parsed and decoded by the app's codec, so an
  in-process run sees exactly the values (and rounding) a UDP run does;
* :class:`UdpProxy` -- a datagram relay between two ports that can cut a link.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from testkit import free_udp_port


@contextmanager
def app_thread(cfg=None, **opts) -> Iterator:
    """A CompanionApp listening on two free ``udpin`` ports, running in a thread; yields
    ``(app, uav_port, ugv_port)``.  ``opts`` go to AppOptions (URLs may be given); ``arm``
    is True unless given: the simulator's Rover boots in HOLD, disarmed, and the test's
    companion is its operator."""
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.app.runner import AppOptions, CompanionApp

    pu, pg = free_udp_port(), free_udp_port()
    kw = {"keep_outputs": True, "record_latency": opts.pop("record_latency", False)}
    console = opts.pop("console", None)
    opts.setdefault("arm", True)
    o = AppOptions(uav_url=opts.pop("uav_url", f"udpin:127.0.0.1:{pu}"),
                   ugv_url=opts.pop("ugv_url", f"udpin:127.0.0.1:{pg}"), **opts)  # fmt: skip
    app = CompanionApp(o, cfg if cfg is not None else companion_config(), console=console, **kw)
    errors: list[BaseException] = []

    def target():
        try:
            app.run()
        except BaseException as exc:  # handed to the test
            errors.append(exc)

    th = threading.Thread(target=target, name="companion-app", daemon=True)
    th.start()
    try:
        yield app, pu, pg
    finally:
        app.stop()
        th.join(timeout=30)
        assert not th.is_alive(), "the app did not stop"
        if errors:
            raise errors[0]


def sim_args(pu: int, pg: int, *extra: str) -> list[str]:
    """coopnav-sim sending its UAV to ``pu`` and its UGV to ``pg``."""
    return ["--uav", f"udpout:127.0.0.1:{pu}", "--ugv", f"udpout:127.0.0.1:{pg}", "--quiet",
            *extra]  # fmt: skip


def wait_until(pred, timeout_s: float, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step_s)
    return bool(pred())


class LoopLink:
    """A simulator-side link with no socket (what a SimEndpoint needs of a Link): each item
    it sends is encoded by the simulator's codec, framed, parsed and decoded by an app-side
    codec into ``sink``.  :meth:`back` carries the app's commands the other way."""

    def __init__(self, sysid: int, imu_dt_s: float, sink: list):
        from coopnav_mav.link.codec import Codec
        from coopnav_mav.link.framing import FrameBuilder, FrameParser

        vehicles = {1: "uav", 2: "ugv"}
        self.codec = Codec(vehicles=vehicles, imu_dt_s=imu_dt_s)  # the simulator's side
        self.counters = self.codec.counters
        self.builder = FrameBuilder(sysid, 1)
        self.app = Codec(vehicles=vehicles)  # the companion's side
        self.parser = FrameParser(self.app.crc_extra, counters=self.app.counters)
        self.app_builder = FrameBuilder(250, 191)
        self.sim_parser = FrameParser(self.codec.crc_extra, counters=self.codec.counters)
        self.sink = sink
        self.sysid = sysid

    def send(self, item) -> int:
        if hasattr(item, "pack"):
            parts = [self.codec.encode_message(item)]
        else:
            parts = self.codec.encode(item)
        for part in parts:
            for fr in self.parser.feed(self.builder.build(*part)):
                self.sink.extend(self.app.decode(fr))
        return len(parts)

    def back(self, item) -> list:
        """An app-side item as the simulator decodes it."""
        out = []
        for part in self.app.encode(item):
            for fr in self.sim_parser.feed(self.app_builder.build(*part)):
                out.extend(self.codec.decode(fr))
        return out


def inprocess_run(scenario, seed: int, cfg):
    """The lockstep run in-process: World + the companion's feed, every event through the
    wire's encoding and decoding (:class:`LoopLink`, one per vehicle, as the two UDP links),
    the simulator's WAITING word after each epoch's events as coopnav-sim sends it, and the
    commands back through the UGV endpoint into ``World.command`` at the same epochs.
    Returns the companion's outputs."""
    from coopnav_mav.core.epochs import EVENT_TYPES
    from coopnav_mav.core.feed import CompanionFeed
    from coopnav_mav.core.types import GnssEpoch, SimStatus, UgvGoto
    from coopnav_mav.link.messages import EpochAck
    from sitl_sim.endpoints import UavEndpoint, UgvEndpoint
    from sitl_sim.world import World

    world = World(scenario, seed)
    sinks: dict[str, list] = {"uav": [], "ugv": []}
    imu_dt = 1.0 / scenario.imu_hz
    uav_link, ugv_link = LoopLink(1, imu_dt, sinks["uav"]), LoopLink(2, imu_dt, sinks["ugv"])
    uav, ugv = UavEndpoint(uav_link, world), UgvEndpoint(ugv_link, world)
    feed = CompanionFeed(cfg)
    inputs = (*EVENT_TYPES, SimStatus)
    outputs: list = []

    def hello(t):  # what Simulation._heartbeats sends: the boot-time references
        for ep in (uav, ugv):
            ep.send_heartbeat()
            ep.send_system_time(t)

    t0 = world.t_gps_s
    hello(t0)
    next_hb = t0 + 1.0
    while world.tick < world.n_ticks:
        events = world.step()
        t = world.t_gps_s
        if t >= next_hb - 1e-9:
            hello(t)
            next_hb += 1.0
        for e in events:  # one event at a time: the world's order
            uav.publish([e])
            ugv.publish([e])
        epoch = next((e for e in events if type(e) is GnssEpoch and e.vehicle == "uav"), None)
        if epoch is not None:  # the simulator's lockstep word, on both links
            word = SimStatus(epoch.t_gps_s, epoch.epoch_seq, "lockstep", "waiting")
            uav_link.send(word)
            ugv_link.send(word)
        for name, sink in sinks.items():
            for item in sink:
                if isinstance(item, inputs):
                    feed.push(name, item)
            sink.clear()
        for rel in feed.releases():
            outs = feed.release(rel)
            if rel.end is None:
                continue
            outputs.extend(outs)
            end = rel.end
            goto = next((o for o in outs if isinstance(o, UgvGoto)), None)
            back = []
            if goto is not None:
                back += ugv_link.back(goto)
            action = "goto" if goto is not None else "hold"
            back += ugv_link.back(EpochAck(end.t_gps_s, end.epoch_seq, action))
            for item in back:
                ugv.dispatch(item)
    return outputs


class UdpProxy:
    """Relays datagrams between a vehicle (``udpout`` to :attr:`port`) and a companion
    listening on ``dest_port``.  ``cut_up`` drops the vehicle's datagrams, ``cut_down``
    the companion's (``cut`` both); ``tap(data) -> [datagrams]`` replaces each of the
    vehicle's datagrams by what it returns (the companion sees them all coming from the
    proxy, the address it locked onto)."""

    def __init__(self, dest_port: int, tap=None):
        self.port = free_udp_port()
        self.dest = ("127.0.0.1", dest_port)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", self.port))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.tap = tap
        self.vehicle = None
        self.cut_up = False
        self.cut_down = False
        self.dropped = 0
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="udp-proxy", daemon=True)
        self._th.start()

    @property
    def cut(self) -> bool:
        return self.cut_up and self.cut_down

    @cut.setter
    def cut(self, value: bool) -> None:
        self.cut_up = self.cut_down = bool(value)

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            r, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for s in r:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.front:
                    self.vehicle = addr
                    if self.cut_up:
                        self.dropped += 1
                        continue
                    for d in self.tap(data) if self.tap is not None else (data,):
                        self.back.sendto(d, self.dest)
                elif self.cut_down:
                    self.dropped += 1
                elif self.vehicle is not None:
                    self.front.sendto(data, self.vehicle)

    def close(self) -> None:
        self._stop.set()
        self._th.join(timeout=5)
        self.front.close()
        self.back.close()
