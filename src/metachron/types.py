"""Array type aliases shared by every module (one definition each)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: A float64 array of any shape: fields ``h``, delays ``tau``, phases.
FloatArray = NDArray[np.float64]
#: An int64 array of any shape: indices, winding numbers.
IntArray = NDArray[np.int64]

__all__ = ["FloatArray", "IntArray"]
