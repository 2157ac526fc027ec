"""Pure navigation core: no sockets, no pymavlink/mavsdk/rich, no wall clock.

Everything here is a function of its inputs (and of explicit seeds), so the live app,
the replay tool and the experiment runner drive the same code and get the same numbers.
"""
