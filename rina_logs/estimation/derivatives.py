"""Zero-phase differentiation of sampled signals (Savitzky–Golay), batched over columns."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

FloatArray = npt.NDArray[np.float64]


def differentiate(x: FloatArray, dt: float, window: int, order: int) -> FloatArray:
    """Return dx/dt (same shape as ``x``, time on axis 0) by a Savitzky–Golay fit of ``order`` over ``window`` samples.

    The fit is centred (zero phase); the ends use the polynomial fitted to the first/last window.
    Segments shorter than the window fall back to central differences (``np.gradient``).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        return np.zeros_like(x)
    if n < window:
        return np.asarray(np.gradient(x, dt, axis=0), dtype=np.float64)
    return np.asarray(savgol_filter(x, window, order, deriv=1, delta=dt, axis=0, mode="interp"), dtype=np.float64)


def smooth(x: FloatArray, window: int, order: int) -> FloatArray:
    """Return ``x`` smoothed by a zero-phase Savitzky–Golay fit (unchanged when shorter than the window)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < window:
        return x.copy()
    return np.asarray(savgol_filter(x, window, order, axis=0, mode="interp"), dtype=np.float64)
