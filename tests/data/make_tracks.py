#!/usr/bin/env python3
"""Regenerates the TUM-format test tracks in this folder (kidney.csv, chicane_open.csv)."""
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))
HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def write(name, rows, comment):
    with open(os.path.join(HERE, name), "w") as f:
        f.write(f"# {comment}\n")
        f.write(HEADER)
        for x, y, wr, wl in rows:
            f.write(f"{x:.6f},{y:.6f},{wr:.4f},{wl:.4f}\n")


def kidney():
    # Limacon r = b + a cos(theta) with a > b / 2: a closed bean with one concave bend
    # (radius ~3.1 m there, ~2.9 m at the tightest convex bends), about 50 m around.
    a, b, n = 4.5, 7.0, 100
    rows = []
    for i in range(n + 1):  # the last row repeats the first: the loader detects a closed track
        th = 2 * math.pi * (i % n) / n
        r = b + a * math.cos(th)
        w = 1.2 + 0.1 * math.sin(2 * th)
        rows.append((r * math.cos(th) - 4.0, r * math.sin(th), w, w))
    return rows


def chicane():
    rows, x, y, th, w, step = [], 0.0, 0.0, 0.0, 1.1, 0.5
    rows.append((x, y, w, w))

    def straight(length):
        nonlocal x, y
        k = round(length / step)
        for _ in range(k):
            x += length / k * math.cos(th)
            y += length / k * math.sin(th)
            rows.append((x, y, w, w))

    def arc(radius, deg):
        nonlocal x, y, th
        ang = math.radians(deg)
        sg = 1 if ang > 0 else -1
        cx, cy, th0 = x - sg * radius * math.sin(th), y + sg * radius * math.cos(th), th
        k = max(2, round(radius * abs(ang) / step))
        for i in range(1, k + 1):
            th = th0 + ang * i / k
            x, y = cx + sg * radius * math.sin(th), cy - sg * radius * math.cos(th)
            rows.append((x, y, w, w))

    straight(11.0)  # 3 m grid, then 8 m to the chicane
    arc(4.0, -60)
    arc(4.0, 120)
    arc(4.0, -60)
    straight(6.0)
    return rows


write("kidney.csv", kidney(), "kidney: closed limacon test track, ~50 m, half-widths 1.1-1.3 m")
write("chicane_open.csv", chicane(), "chicane_open: open test track, 3 m grid, chicane, ~34 m")
