"""A pure-Python computation of fixed work, the control of bench/inflation_bench.py: what a
computation without numpy costs in the server and out of it."""

from __future__ import annotations

_COLS = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_PAIRS = ((1, 2), (2, 0), (0, 1))


def control(P: list[list[list[float]]]) -> list[list[list[float]]]:
    """T[n][u][v] = [rows of P_1 but n | P_2[u] | P_3[v]] by 2x2 minors, in plain Python."""
    P1, P2, P3 = P[0], P[1], P[2]
    T = []
    for n in range(3):
        a, b = P1[_PAIRS[n][0]], P1[_PAIRS[n][1]]
        m = [a[c] * b[d] - a[d] * b[c] for c, d in _COLS]
        slab = []
        for u in range(3):
            r = P2[u]
            row = []
            for v in range(3):
                s = P3[v]
                w = [r[c] * s[d] - r[d] * s[c] for c, d in _COLS]
                row.append(m[0] * w[5] - m[1] * w[4] + m[2] * w[3] + m[3] * w[2]
                           - m[4] * w[1] + m[5] * w[0])
            slab.append(row)
        T.append(slab)
    return T


CONTROL_CAMERAS = [[[float((7 * c + 3 * u + v) % 5 - 2) + 0.25 * v for v in range(4)]
                    for u in range(3)] for c in range(3)]
