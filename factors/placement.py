"""Compiled (numba) placement of points given in joint frames, inside other kernels.

The batched kinematics' point kernels and the families' compiled searches all place points
with it, from the joint frames of every configuration (root_R_joint (B, nj, 3, 3),
root_p_joint (B, nj, 3)): the same positions to the last bit wherever they are computed.
Metres, root frame.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, inline="always")
def place_point(JR, Jp, b, j, local, s):
    """Root-frame position (x, y, z) of point local[s] of joint j at configuration b."""
    a0, a1, a2 = local[s, 0], local[s, 1], local[s, 2]
    x0 = Jp[b, j, 0] + JR[b, j, 0, 0] * a0 + JR[b, j, 0, 1] * a1 + JR[b, j, 0, 2] * a2
    x1 = Jp[b, j, 1] + JR[b, j, 1, 0] * a0 + JR[b, j, 1, 1] * a1 + JR[b, j, 1, 2] * a2
    x2 = Jp[b, j, 2] + JR[b, j, 2, 0] * a0 + JR[b, j, 2, 1] * a1 + JR[b, j, 2, 2] * a2
    return x0, x1, x2
