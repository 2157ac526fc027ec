"""``coopnav-sim``: the simulated world.

* ``coopnav-sim generate --scenario NAME --duration S --seed N --out FILE.npz`` writes a data
  set with truth, no network (``sitl_sim.generate``).
* ``coopnav-sim --uav URL --ugv URL [...]`` serves the simulated UAV and UGV as MAVLink
  systems (``sitl_sim.mavsim``).
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "generate":
        from sitl_sim.generate import main as generate_main

        return generate_main(argv[1:])
    from sitl_sim.mavsim import main as serve_main

    return serve_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
