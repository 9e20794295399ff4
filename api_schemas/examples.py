"""Canonical inputs for the examples shown in /docs (they work when pasted there).

Three cameras with distinct, non-collinear centres (0,0,0), (-1,0,0), (0,-1,0); the image
points and lines are the projections of the space points (1,2,4), (-2,1,2) and (3,-1,1).
"""

from __future__ import annotations

from pydantic import JsonValue

P1: JsonValue = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
P2: JsonValue = [[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
P3: JsonValue = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]]

# The tensor of (P1, P2, P3) for view 1 (eq. 22), T[n][u][v].
TENSOR: JsonValue = [
    [[-1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
    [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
]

# Two space lines seen in views 2 and 3; transferred to view 1 they give
# (0,-10,5) and (6,11,-7) up to scale.
LINES_J: JsonValue = [[0.0, -8.0, 4.0], [6.0, 14.0, -10.0]]
LINES_K: JsonValue = [[-2.0, -10.0, 8.0], [3.0, 11.0, -9.0]]

# Two space points seen in views 1 and 2; in view 3 they are (1,3,4) and (3,0,1).
POINTS_1: JsonValue = [[1.0, 2.0, 4.0], [3.0, -1.0, 1.0]]
POINTS_2: JsonValue = [[2.0, 2.0, 4.0], [4.0, -1.0, 1.0]]
