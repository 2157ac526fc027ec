"""Measurement models of the navigation filter, one module each (navlie / ArduPilot style).

Each module gives ``predict`` (the modelled observable), ``jacobian`` (its partials with
respect to the error state's inputs it depends on) and ``noise`` (the white-noise variance
left over once the correlated errors are states):

* :mod:`.pseudorange` -- code pseudorange, and the satellite geometry both GNSS models share;
* :mod:`.carrier` -- carrier phase in metres with its float ambiguity;
* :mod:`.uwb_range` -- UWB range to a moving anchor (the paper's Eq. 9-10).

The models are pure functions of arrays; the :class:`~coopnav_mav.core.navigator.Navigator`
maps their partials onto columns of ``H``.
"""

from coopnav_mav.core.models import carrier, pseudorange, uwb_range

__all__ = ["carrier", "pseudorange", "uwb_range"]
