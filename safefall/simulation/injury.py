"""Head injury measures from the head's acceleration: HIC15 and the peak acceleration.

The thesis scores a fall by the head's impact velocity and force (section 4.2). Injury research
scores a head impact by its acceleration pulse. The Head Injury Criterion over windows of at most
15 ms (Mertz et al. 1997; the US and EU automotive standards) is

    HIC15 = max over t1 < t2, t2 - t1 <= 15 ms of (t2 - t1) * [ 1/(t2 - t1) * integral a(t) dt ]^2.5,

with a the resultant head acceleration in g and times in s. HIC15 = 700 is the threshold of the
standards (about a 5 % risk of a severe, AIS 4+, head injury). Peak head accelerations of
146-502 g were measured over 107 reconstructed dummy falls (Hajiaghamemar et al. 2015).

The acceleration is the head-centre accelerometer of the MJCF (``accel_head``), sampled once per
physics step (1 ms at the 1 kHz test rate). With MuJoCo's soft contacts (contact time constant
15 ms, ``env.physics.contact_solref``) an impact pulse lasts longer and peaks lower than on a
real floor, so, like the contact forces, both figures compare controllers on one model; they are
not injury predictions.
"""

from __future__ import annotations

import numpy as np

#: Longest window of HIC15 (s).
HIC_WINDOW_S = 0.015
#: HIC15 of the automotive standards' threshold (FMVSS 208; ~5 % risk of AIS 4+ head injury).
HIC15_THRESHOLD = 700.0


def hic(accel_g: np.ndarray, dt: float, window_s: float = HIC_WINDOW_S) -> float:
    """HIC of one acceleration trace ``accel_g`` [T] (resultant, in g) sampled every ``dt`` s.

    Each sample holds for one step (the physics integrates with it held), so the integral over
    samples i..j-1 is ``dt * sum``; windows span 1 to ``window_s / dt`` samples."""
    a = np.asarray(accel_g, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"accel_g must be one trace [T], got shape {a.shape}")
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt}")
    if a.size == 0:
        return 0.0
    cum = np.concatenate([[0.0], np.cumsum(np.abs(a)) * dt])
    longest = max(1, min(a.size, int(np.floor(window_s / dt + 1e-9))))
    best = 0.0
    for lag in range(1, longest + 1):
        span = lag * dt
        mean = (cum[lag:] - cum[:-lag]) / span
        best = max(best, float((span * mean ** 2.5).max()))
    return best


def head_injury(accel_g: np.ndarray, dt: float) -> dict[str, float]:
    """``hic15`` and ``peak_acceleration_g`` of one fall's head acceleration trace (g)."""
    a = np.asarray(accel_g, dtype=float)
    return {"hic15": hic(a, dt), "peak_acceleration_g": float(np.abs(a).max()) if a.size else 0.0}
