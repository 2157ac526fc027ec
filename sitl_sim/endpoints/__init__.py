"""MAVLink faces of the simulated vehicles: :mod:`uav` (system 1: sensors for the
companion) and :mod:`ugv` (system 2: an ArduPilot-Rover-like vehicle)."""

from sitl_sim.endpoints.uav import UavEndpoint
from sitl_sim.endpoints.ugv import UgvEndpoint

__all__ = ["UavEndpoint", "UgvEndpoint"]
