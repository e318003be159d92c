#!/usr/bin/env python3
"""The design part of the finish15k job, as a closed binary STL.

The part finish15k.nc (make_jobs.py) finishes: the 120 x 95 x 12 mm stock
whose top, inside x 10..110, y 10..85, is the surface
z = -6 + 2.5 sin(x / 14) cos(y / 11) the ball's tip follows, and 0
elsewhere (a steep step of one cell between the two). A heightfield of
CELLS_X x CELLS_Y cells (two triangles each), four walls down to z = -12 and
a bottom fanned from its centre.

    python3 make_design.py OUT.stl [CELLS_X CELLS_Y]

The default 800 x 633 cells give 1 012 800 triangles on top (1 021 398 in
all): the design of `render --design`'s benchmark (bench/gpu/run.sh
deviation). Coarser grids are quick to make for a look.
"""

import math
import struct
import sys

X0, X1, Y0, Y1, BOTTOM = 0.0, 120.0, 0.0, 95.0, -12.0


def height(x, y):
    if 10.0 <= x <= 110.0 and 10.0 <= y <= 85.0:
        return -6.0 + 2.5 * math.sin(x / 14.0) * math.cos(y / 11.0)
    return 0.0


def main():
    out = sys.argv[1]
    nx = int(sys.argv[2]) if len(sys.argv) > 2 else 800
    ny = int(sys.argv[3]) if len(sys.argv) > 3 else 633
    xs = [X0 + (X1 - X0) * i / nx for i in range(nx + 1)]
    ys = [Y0 + (Y1 - Y0) * j / ny for j in range(ny + 1)]
    top = [[(x, y, height(x, y)) for x in xs] for y in ys]
    tris = []
    # Top, counter-clockwise seen from above (outward +z).
    for j in range(ny):
        for i in range(nx):
            a, b = top[j][i], top[j][i + 1]
            c, d = top[j + 1][i + 1], top[j + 1][i]
            tris.append((a, b, c))
            tris.append((a, c, d))
    # The boundary counter-clockwise seen from above.
    ring = (
        [top[0][i] for i in range(nx)]
        + [top[j][nx] for j in range(ny)]
        + [top[ny][i] for i in range(nx, 0, -1)]
        + [top[j][0] for j in range(ny, 0, -1)]
    )
    centre = ((X0 + X1) / 2, (Y0 + Y1) / 2, BOTTOM)
    for k in range(len(ring)):
        p, q = ring[k], ring[(k + 1) % len(ring)]
        pb, qb = (p[0], p[1], BOTTOM), (q[0], q[1], BOTTOM)
        # The wall below edge p -> q faces outward (to its right).
        tris.append((p, pb, qb))
        tris.append((p, qb, q))
        # The bottom faces -z.
        tris.append((centre, qb, pb))
    with open(out, "wb") as f:
        f.write(b"finish15k design".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        pack = struct.Struct("<12fH").pack
        for a, b, c in tris:
            f.write(pack(0.0, 0.0, 0.0, *a, *b, *c, 0))
    print(out, len(tris), "triangles")


if __name__ == "__main__":
    main()
