"""Canonical inputs for the examples shown in /docs (they work when pasted there).

Three cameras P_i = [I | t_i] with t = (0,0,0), (1,1,0), (0,1,1): distinct, non-collinear
centres (0,0,0), (-1,-1,0), (0,-1,-1), and a tensor whose slices T[n] all have rank 2. The
image points and lines are the projections of the space points (1,2,4), (-2,1,2), (3,-1,1),
none of them on the trifocal plane x - y + z = 0.
"""

from __future__ import annotations

from pydantic import JsonValue

P1: JsonValue = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
P2: JsonValue = [[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]]
P3: JsonValue = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]]

# The tensor of (P1, P2, P3) for view 1 (eq. 22), T[n][u][v].
TENSOR: JsonValue = [
    [[-1.0, 1.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]],
    [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 1.0, 1.0]],
]

# The lines through (1,2,4), (-2,1,2) and through (1,2,4), (3,-1,1), seen in views 2 and 3;
# transferred to view 1 they give (0,-10,5) and (6,11,-7) up to scale.
LINES_J: JsonValue = [[-2.0, -8.0, 7.0], [3.0, 14.0, -12.0]]
LINES_K: JsonValue = [[-1.0, -13.0, 8.0], [6.0, 13.0, -9.0]]

# The points (1,2,4) and (3,-1,1) in views 1 and 2; in view 3 they are (1,3,5) and (3,0,2).
POINTS_1: JsonValue = [[1.0, 2.0, 4.0], [3.0, -1.0, 1.0]]
POINTS_2: JsonValue = [[2.0, 3.0, 4.0], [4.0, 0.0, 1.0]]
