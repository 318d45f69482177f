"""Results as numpy arrays, when numpy is installed.

The server's answers are JSON: vectors are lists of numbers and matrices
lists of rows. :func:`to_arrays` turns every such list (a rectangular,
all-number nesting) into a ``numpy.ndarray`` and leaves everything else
(objects, strings, lists of objects, lists with nulls) as it is, walking
into dicts and lists of other things. Without numpy, ``HAVE_NUMPY`` is
False and :func:`to_arrays` raises ImportError.
"""

from numbers import Real
from typing import Any

try:  # optional
    import numpy as _np
    HAVE_NUMPY = True
except ImportError:  # pragma: no cover - depends on the machine
    _np = None
    HAVE_NUMPY = False

__all__ = ["HAVE_NUMPY", "to_arrays"]


def _shape(value: Any):
    """The shape of a rectangular all-number nested list, or None."""
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, Real):
        return ()
    if not isinstance(value, list) or not value:
        return None
    first = _shape(value[0])
    if first is None:
        return None
    for v in value[1:]:
        if _shape(v) != first:
            return None
    return (len(value),) + first


def to_arrays(value: Any) -> Any:
    """A copy of a decoded JSON answer with numeric lists as numpy arrays.

    Integer lists become integer arrays, any list with a float becomes
    float64. Raises ImportError when numpy is not installed.
    """
    if not HAVE_NUMPY:
        raise ImportError("numpy is not installed: pip install numpy (or python3-numpy)")
    if isinstance(value, dict):
        return {k: to_arrays(v) for k, v in value.items()}
    if isinstance(value, list):
        shape = _shape(value)
        if shape:  # a non-empty numeric list
            return _np.asarray(value)
        return [to_arrays(v) for v in value]
    return value
