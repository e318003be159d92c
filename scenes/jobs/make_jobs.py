#!/usr/bin/env python3
"""Writes the benchmark jobs of this folder (run from anywhere):

- pocket6k.nc: pocketing with three flat end mills (T11 10 mm roughing, T12
  6 mm, T13 3 mm), concentric loops with arc corners at several depths:
  thousands of coplanar flat bottoms, about 6 000 lines.
- finish15k.nc: 3D finishing with a 6 mm ball end mill (T14), raster rows
  over a smooth surface, 15 000 moves.

Both in the style of a Fusion 360 / Haas post (line numbers, G43, G53).
"""
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def fmt(v):
    s = f"{v:.4f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


class Writer:
    def __init__(self):
        self.lines = []
        self.n = 0

    def __call__(self, text):
        self.n += 5
        self.lines.append(f"N{self.n} {text}")

    def comment(self, text):
        self.lines.append(f"({text})")

    def save(self, name, title):
        body = "\n".join(self.lines)
        with open(os.path.join(HERE, name), "w") as f:
            f.write(f"%\nO1002 ({title})\n{body}\n%\n")


def header(w):
    w("G90 G94 G17")
    w("G21")
    w("G53 G0 Z0.")


def tool_change(w, t, label):
    w("G53 G0 Z0.")
    w.comment(label)
    w(f"T{t} M6")
    w("S12000 M3")
    w("G54")


def loop(w, x0, y0, x1, y1, r):
    """A closed rectangle with corner arcs of radius r, counter-clockwise,
    starting at the middle of the bottom edge."""
    xm = (x0 + x1) / 2
    w(f"G1 X{fmt(x1 - r)} Y{fmt(y0)}")
    w(f"G3 X{fmt(x1)} Y{fmt(y0 + r)} I0. J{fmt(r)}")
    w(f"G1 Y{fmt(y1 - r)}")
    w(f"G3 X{fmt(x1 - r)} Y{fmt(y1)} I{fmt(-r)} J0.")
    w(f"G1 X{fmt(x0 + r)}")
    w(f"G3 X{fmt(x0)} Y{fmt(y1 - r)} I0. J{fmt(-r)}")
    w(f"G1 Y{fmt(y0 + r)}")
    w(f"G3 X{fmt(x0 + r)} Y{fmt(y0)} I{fmt(r)} J0.")
    w(f"G1 X{fmt(xm)}")


def pocket(w, cx, cy, width, height, tool_r, depths, step, feed):
    for z in depths:
        # From the outer loop inwards.
        k = 0
        while True:
            off = tool_r + k * step
            x0, y0 = cx - width / 2 + off, cy - height / 2 + off
            x1, y1 = cx + width / 2 - off, cy + height / 2 - off
            if x1 - x0 < 2 * tool_r or y1 - y0 < 2 * tool_r:
                break
            r = max(tool_r, min(3.0, (x1 - x0) / 4, (y1 - y0) / 4))
            if k == 0:
                w(f"G0 X{fmt((x0 + x1) / 2)} Y{fmt(y0)}")
                w("G0 Z2.")
                w(f"G1 Z{fmt(z)} F{feed / 3:.0f}.")
                w(f"F{feed:.0f}.")
            else:
                w(f"G1 X{fmt((x0 + x1) / 2)} Y{fmt(y0)}")
            loop(w, x0, y0, x1, y1, r)
            k += 1
        w("G0 Z5.")


def pocket6k():
    w = Writer()
    header(w)
    big = [(35 + 65 * i, 35 + 55 * j) for i in range(3) for j in range(2)]
    tool_change(w, 11, "ROUGHING: T11 10 MM FLAT")
    w("G0 X0. Y0.")
    w("G43 Z15. H11")
    for cx, cy in big:
        pocket(w, cx, cy, 58, 48, 5.0, [-1.5 * k for k in range(1, 9)], 3.5, 1200)
    tool_change(w, 12, "REST: T12 6 MM FLAT")
    w("G0 X0. Y0.")
    w("G43 Z15. H12")
    for cx, cy in big:
        pocket(w, cx, cy, 40, 30, 3.0, [-13.0, -14.0, -15.0], 2.0, 900)
    tool_change(w, 13, "DETAIL: T13 3 MM FLAT")
    w("G0 X0. Y0.")
    w("G43 Z15. H13")
    # Small pockets along the top edge, three rows of five.
    for i in range(5):
        for j in range(3):
            pocket(w, 22 + 39 * i, 118 + 10 * j, 14, 8, 1.5, [-0.75 * k for k in range(1, 9)], 1.0, 600)
    w("G53 G0 Z0.")
    w("M30")
    w.save("pocket6k.nc", "POCKET6K - BENCHMARK JOB")
    return len(w.lines)


def finish15k():
    w = Writer()
    header(w)
    tool_change(w, 14, "3D FINISH: T14 6 MM BALL")
    rows, cols = 150, 101
    x0, x1, y0, y1 = 10.0, 110.0, 10.0, 85.0

    def z(x, y):
        return -6.0 + 2.5 * math.sin(x / 14.0) * math.cos(y / 11.0)

    w(f"G0 X{fmt(x0)} Y{fmt(y0)}")
    w("G43 Z15. H14")
    w("G0 Z2.")
    w(f"G1 Z{fmt(z(x0, y0))} F600.")
    w("F2000.")
    for r in range(rows):
        y = y0 + (y1 - y0) * r / (rows - 1)
        xs = [x0 + (x1 - x0) * c / (cols - 1) for c in range(cols)]
        if r % 2:
            xs.reverse()
        if r:
            w(f"G1 X{fmt(xs[0])} Y{fmt(y)} Z{fmt(z(xs[0], y))}")
        for x in xs[1:]:
            w(f"G1 X{fmt(x)} Z{fmt(z(x, y))}")
    w("G0 Z15.")
    w("G53 G0 Z0.")
    w("M30")
    w.save("finish15k.nc", "FINISH15K - BENCHMARK JOB")
    return len(w.lines)


if __name__ == "__main__":
    print("pocket6k.nc", pocket6k(), "lines")
    print("finish15k.nc", finish15k(), "lines")
