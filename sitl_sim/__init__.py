"""sitl_sim: the built-in simulated world (orbits, errors, masks, UAV, UGV, UWB) and its
MAVLink endpoints.  May import ``coopnav_mav.core`` and ``coopnav_mav.link``; never the reverse."""
