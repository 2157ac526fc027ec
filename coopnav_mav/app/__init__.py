"""The companion application: ``coopnav run`` and ``coopnav demo``.

* :mod:`.config` -- the companion's TOML configuration (every driver's ``CompanionConfig``:
  live, demo, replay);
* :mod:`.ugvctl` -- the UGV's supervisor (GUIDED, arming, waypoints, their checks);
* :mod:`.viewmodel` -- the companion's state as the dashboard's view;
* :mod:`.runner` -- the loop (the sockets into the core's one feed,
  :mod:`coopnav_mav.core.feed`); :mod:`.cli` -- the two subcommands.
"""

__all__ = ["companion_config"]


def __getattr__(name: str):
    # imported when asked for: the command line (app.cli) must not pull in the core
    if name in __all__:
        from coopnav_mav.app import config

        return getattr(config, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
