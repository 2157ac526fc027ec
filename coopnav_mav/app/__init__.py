"""The companion application: ``coopnav run`` and ``coopnav demo``.

* :mod:`.config` -- the companion's TOML configuration and :func:`build_companion`, the
  one place every driver (live, demo, replay) builds its ``Companion``;
* :mod:`.epochs` -- the end of each epoch and the order of the events;
* :mod:`.feed` -- the input path (assembler, ``Companion.step``, record) the live app and
  ``coopnav replay`` share;
* :mod:`.ugvctl` -- the UGV's supervisor (GUIDED, arming, waypoints, their checks);
* :mod:`.viewmodel` -- the companion's state as the dashboard's view;
* :mod:`.runner` -- the loop; :mod:`.cli` -- the two subcommands.
"""

from coopnav_mav.app.config import build_companion, companion_config

__all__ = ["build_companion", "companion_config"]
