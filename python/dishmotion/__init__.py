"""dishmotion: positioning of the actuator-driven mechanisms of radio telescopes.

The C++ library from Python. Units are SI and radians, as in the library: metres, seconds, kelvin; convert at
the edges with ``dishmotion.units`` (``units.mm_to_m``, ``units.deg_to_rad``, ...). Functions that take arrays
run their loop in C++; errors are ``dishmotion.InputError``, ``LimitError`` (with ``quantity``, ``value``,
``lower``, ``upper``), ``ConfigError`` (with ``source``, ``line``) and ``SingularityError``, all subclasses of
``dishmotion.Error``.

    >>> import numpy as np, dishmotion as dm
    >>> s = dm.medicina_subreflector()
    >>> s.inverse_many(np.zeros((3, 5)))            # three poses → (3, 5) readings [m]
"""

import numpy as _np

from ._dishmotion import *  # noqa: F401,F403
from ._dishmotion import __version__, drives, motion, operations, units  # noqa: F401
from ._dishmotion import XyMount as _XyMount


def _xy_evaluate(self, az, el):
    """Sky → axes, lengths and partials over arrays of az, el [rad] (broadcast together).

    Returns a dict of arrays of the broadcast shape: alpha, beta [rad], x, y [m], the partials dx_daz, dx_del,
    dy_daz, dy_del [m/rad] and dalpha_daz, dalpha_del, dbeta_daz, dbeta_del, keyhole_distance [rad], and
    ``status`` (POINT_OK, POINT_KEYHOLE, POINT_OUTSIDE_X, POINT_OUTSIDE_Y); where status is not POINT_OK the
    values are NaN, never a guess. An elevation outside [0, pi/2] or a NaN raises InputError.
    """
    a, e = _np.broadcast_arrays(_np.asarray(az, dtype=float), _np.asarray(el, dtype=float))
    return self._evaluate(_np.ascontiguousarray(a), _np.ascontiguousarray(e))


def _xy_forward(self, x, y):
    """Actuator lengths [m] → (az, el) [rad] over arrays (broadcast together)."""
    a, b = _np.broadcast_arrays(_np.asarray(x, dtype=float), _np.asarray(y, dtype=float))
    return self._forward(_np.ascontiguousarray(a), _np.ascontiguousarray(b))


_XyMount.evaluate = _xy_evaluate
_XyMount.forward = _xy_forward
