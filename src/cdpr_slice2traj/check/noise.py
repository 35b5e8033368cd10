"""The finite-difference noise floor of a trajectory file's written digits.

The samples of a planned trajectory are exact but for the rounding of the numbers written:
lengths rounded to a resolution q (1e-9 m for 9 decimals; the spacing of doubles in an
MCAP file) carry independent errors uniform in +-q/2, standard deviation s_l = q/sqrt(12).
A difference stencil with coefficients c turns them into an error of standard deviation
s_l ||c||_2 on each length, and the forward kinematics into a position error of rms
magnitude s_l G (``kinematics.position_noise_gain``, G = sqrt(trace((M M^T)^-1))), which
bounds its component along the velocity or the acceleration. So the noise floor sigma of
each reading at sample k is, with H = h dt:

    speed, step            s_l G sqrt(2) / (2 dt),   s_l G sqrt(2)
    acceleration           s_l G sqrt(6) / dt^2
    tangential, total jerk s_l G sqrt(10) / (2 H^3)  (the tangential jerk's one-sided
                           difference next to a slow tangent: s_l G sqrt(20) / H^3)
    cable speed, accel,    s_l sqrt(2) / (2 dt),  s_l sqrt(6) / dt^2,  s_l sqrt(10) / (2 H^3)
      jerk
    tension (per kg)       s_l G^2 sqrt(6) / dt^2    (tau = W (g - a), ||W||_F = G)
      and tension margin     (more than 3 cables: the minimum-norm W = M^T (M M^T)^-1)
    written tensions vs    s_l G sqrt(6) / dt^2      (the acceleration's)
      motion
    FK residual (N > 3)    s_l sqrt(N - 3)

A statistic of the file's own differences (the MAD of a high-pass residual) would measure
the motion instead wherever its higher derivatives are not small (every jerk step of a
planned profile puts an impulse 40 times the rounding into a fourth difference at 1 kHz,
and a jerk that reverses every few samples puts one into most samples) and reads zero over
rests; the resolution of the digits is what the file tells exactly, so it is measured
(``length_resolution_m``, on the file's first block of samples: 8 MiB of CSV, 65536 MCAP
messages) and propagated. The static tensions and the written tensions' bands are read
from single samples and carry no difference noise worth a tolerance (``None``). The FK
residual of N > 3 lengths is the part of their rounding errors outside the 3-dimensional
range of M^T, a projection onto N - 3 dimensions: its norm, which bounds each cable's
residual, has rms s_l sqrt(N - 3) (three cables: no residual).

Linearised, an error of a stencil on values rounded to q is at most sqrt(3) ||c||_1 /
||c||_2 sigma: 3.3 sigma for the jerk stencil, 2.8 for the second difference, 2.4 for the
first (per cable; the three cables' errors add in the forward kinematics). The check
allows ``noise_sigmas`` (5) sigma: above the single-cable bound, and far in the tail of the
sum over cables.
"""
from __future__ import annotations

import math

import numpy as np

# the tangential jerk's one-sided difference, (1, -3, 3, -1) / H^3, over the 5-point
# stencil (1, -2, 0, 2, -1) / 2H^3: sqrt(20) / (sqrt(10) / 2)
ONE_SIDED_JERK_NOISE = 2.0 * math.sqrt(2.0)

# key -> (stencil norm ||c||_2 as a function of (dt, H), power of the FK gain G)
_STENCILS = {
    "speed": (lambda dt, H: math.sqrt(2) / (2 * dt), 1),
    "accel": (lambda dt, H: math.sqrt(6) / dt ** 2, 1),
    "tangential_jerk": (lambda dt, H: math.sqrt(10) / (2 * H ** 3), 1),
    "jerk": (lambda dt, H: math.sqrt(10) / (2 * H ** 3), 1),
    "cable_speed": (lambda dt, H: math.sqrt(2) / (2 * dt), 0),
    "cable_accel": (lambda dt, H: math.sqrt(6) / dt ** 2, 0),
    "cable_jerk": (lambda dt, H: math.sqrt(10) / (2 * H ** 3), 0),
    "tension_min": (lambda dt, H: math.sqrt(6) / dt ** 2, 2),
    "tension_max": (lambda dt, H: math.sqrt(6) / dt ** 2, 2),
    "tension_margin": (lambda dt, H: math.sqrt(6) / dt ** 2, 2),
    "written_tension_force": (lambda dt, H: math.sqrt(6) / dt ** 2, 1),
    "step": (lambda dt, H: math.sqrt(2), 1),
}


def length_resolution_m(lengths: np.ndarray) -> float:
    """The resolution q of written lengths (N, n): the coarsest 10^-d (d = 0 .. 15) of which
    every value is a multiple (to the doubles' rounding), and never below the spacing of
    doubles at the largest length."""
    L = np.abs(np.asarray(lengths, dtype=float))
    L = L[np.isfinite(L)]
    if not len(L):
        return 0.0
    ulp = float(L.max()) * 2.0 ** -52
    for d in range(16):
        x = L * 10.0 ** d
        if np.all(np.abs(x - np.round(x)) <= 4.0 * ulp * 10.0 ** d):
            return max(10.0 ** -d, ulp)
    return ulp


def noise_scale(key: str, sigma_l: float, dt: float, h: int, n_cables: int = 3):
    """(sigma_l ||c||, power of G) of a quantity: its noise floor is that times G^power;
    None for a quantity without difference noise."""
    if key == "fk_residual":
        return None if n_cables <= 3 else (sigma_l * math.sqrt(n_cables - 3), 0)
    if key not in _STENCILS:
        return None
    norm, power = _STENCILS[key]
    return sigma_l * norm(dt, h * dt), power
