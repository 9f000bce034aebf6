"""The one exception type of the packing package and the checks that raise it.

Every bad parameter is reported as a ``PackingError`` (a ``ValueError``) with a
one-line message that names the parameter, quotes the value and says what
would be accepted, so the command line can print it as it is and exit 2.
"""

import math
import numbers


class PackingError(ValueError):
    """A packing parameter is invalid, or a requested bed cannot be built."""


def require_finite(name, value):
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PackingError(f"{name} = {value!r} is not a number; give a finite real number")
    value = float(value)
    if not math.isfinite(value):
        raise PackingError(f"{name} = {value!r} is not finite; give a finite real number")
    return value


def require_positive(name, value, unit="m"):
    """Return ``value`` as a float, or raise if it is not finite and > 0."""
    value = require_finite(name, value)
    if value <= 0.0:
        raise PackingError(f"{name} = {value!r} {unit} must be > 0; give a positive value")
    return value


def require_non_negative(name, value, unit="m"):
    """Return ``value`` as a float, or raise if it is not finite and >= 0."""
    value = require_finite(name, value)
    if value < 0.0:
        raise PackingError(f"{name} = {value!r} {unit} must be >= 0; give zero or a positive value")
    return value


def require_count(name, value, minimum=1):
    """Return ``value`` as an int, or raise if it is not an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise PackingError(f"{name} = {value!r} is not an integer; give an integer >= {minimum}")
    if value < minimum:
        raise PackingError(f"{name} = {value!r} is too small; give an integer >= {minimum}")
    return int(value)


def require_in_range(name, value, low, high, context=""):
    """Return ``value`` as a float, or raise if it is outside the closed range low..high."""
    value = require_finite(name, value)
    if not low <= value <= high:
        where = f" for {context}" if context else ""
        raise PackingError(
            f"{name} = {value!r} is outside the reachable range {low:g}..{high:g}{where}; "
            "choose a value in that range"
        )
    return value
