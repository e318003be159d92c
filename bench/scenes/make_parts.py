#!/usr/bin/env python3
"""Writes the two mechanical-part benchmark scenes of bench/scenes/.

flange/  : a flange (a stepped disc, OBJ) machined by a bore, a
           counterbore, 8 bolt holes and a face groove milled as 72
           overlapping end-mill positions (binary STL, one file a tool).
plate/   : a plate (binary STL) with a zig-zag pocket milled as 240
           end-mill positions and 12 drilled holes with drill points.

Run from this folder: python3 make_parts.py (deterministic output).
"""
import math, os, struct

def cylinder(cx, cy, cz, r, z0, z1, seg=32, tip=0.0):
    """Closed solid along +z from z0 to z1 (a cone of height `tip` past z1)."""
    pos = []
    for z in (z0, z1):
        for s in range(seg):
            a = 2 * math.pi * s / seg
            pos.append((cx + r * math.cos(a), cy + r * math.sin(a), z))
    c0 = len(pos); pos.append((cx, cy, z0))
    c1 = len(pos); pos.append((cx, cy, z1 + tip))
    tris = []
    for s in range(seg):
        s1 = (s + 1) % seg
        a, b, c, d = s, s1, seg + s, seg + s1
        tris += [(a, b, d), (a, d, c), (c0, b, a), (c1, c, d)]
    return pos, tris

def stepped_disc(r0, h0, r1, h1, seg=96):
    """A disc of radius r0, height h0 with a hub of radius r1 up to h1."""
    pos = []
    rings = [(r0, 0.0), (r0, h0), (r1, h0), (r1, h1)]
    for r, z in rings:
        for s in range(seg):
            a = 2 * math.pi * s / seg
            pos.append((r * math.cos(a), r * math.sin(a), z))
    bot = len(pos); pos.append((0.0, 0.0, 0.0))
    top = len(pos); pos.append((0.0, 0.0, h1))
    tris = []
    for k in range(3):
        for s in range(seg):
            s1 = (s + 1) % seg
            a, b = k * seg + s, k * seg + s1
            c, d = (k + 1) * seg + s, (k + 1) * seg + s1
            if k == 1:  # the annular step faces +z: inner ring is k+1
                tris += [(a, b, d), (a, d, c)]
            else:
                tris += [(a, b, d), (a, d, c)]
    for s in range(seg):
        s1 = (s + 1) % seg
        tris.append((bot, s1, s))
        tris.append((top, 3 * seg + s, 3 * seg + s1))
    return pos, tris

def write_stl(path, pos, tris):
    with open(path, "wb") as f:
        f.write(b"subcast benchmark part".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        for t in tris:
            f.write(struct.pack("<3f", 0, 0, 0))
            for i in t:
                f.write(struct.pack("<3f", *pos[i]))
            f.write(b"\0\0")

def write_obj(path, pos, tris):
    with open(path, "w") as f:
        f.write("# subcast benchmark part\n")
        for p in pos:
            f.write("v %.9g %.9g %.9g\n" % p)
        for t in tris:
            f.write("f %d %d %d\n" % (t[0] + 1, t[1] + 1, t[2] + 1))

def flange():
    os.makedirs("flange/tools", exist_ok=True)
    write_obj("flange/stock.obj", *stepped_disc(1.0, 0.25, 0.45, 0.6))
    tools = []
    tools.append(cylinder(0, 0, 0, 0.22, -0.1, 0.7, 48))            # bore
    tools.append(cylinder(0, 0, 0, 0.32, 0.45, 0.7, 48))            # counterbore
    for k in range(8):                                                # bolt holes
        a = 2 * math.pi * k / 8
        tools.append(cylinder(0.75 * math.cos(a), 0.75 * math.sin(a), 0, 0.07, -0.1, 0.35, 32))
    for k in range(72):                                               # face groove
        a = 2 * math.pi * k / 72
        tools.append(cylinder(0.6 * math.cos(a), 0.6 * math.sin(a), 0, 0.04, 0.2, 0.35, 24))
    for i, (p, t) in enumerate(tools):
        write_stl("flange/tools/t%03d.stl" % i, p, t)

def plate():
    os.makedirs("plate/tools", exist_ok=True)
    # Plate: a box as 12 triangles.
    x0, x1, y0, y1, z0, z1 = -1.0, 1.0, -0.7, 0.7, 0.0, 0.3
    pos = [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
    q = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = [t for a, b, c, d in q for t in ((a, b, c), (a, c, d))]
    write_stl("plate/stock.stl", pos, tris)
    tools = []
    rows = 8
    for r in range(rows):                                             # zig-zag pocket
        y = -0.45 + 0.9 * r / (rows - 1)
        xs = [-0.6 + 1.2 * k / 29 for k in range(30)]
        if r % 2:
            xs.reverse()
        for x in xs:
            tools.append(cylinder(x, y, 0, 0.08, 0.15, 0.4, 24))
    for k in range(12):                                               # drilled holes
        x = -0.85 + 1.7 * (k % 6) / 5
        y = -0.6 if k < 6 else 0.6
        tools.append(cylinder(x, y, 0, 0.04, 0.05, 0.4, 24, 0.0))
    for i, (p, t) in enumerate(tools):
        write_stl("plate/tools/t%03d.stl" % i, p, t)

flange()
plate()
