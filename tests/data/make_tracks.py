#!/usr/bin/env python3
"""Regenerates the TUM-format test tracks in this folder (kidney.csv, chicane_open.csv,
circuit_7km.csv, circuit_tenth.csv)."""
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


# Closed circuits written the way the TUM racetrack database and the F1TENTH racetracks write
# them: the first point is NOT repeated, the last point is one ordinary spacing away from it.
# A layout is a list of straights ("S", length) and arcs ("A", radius, degrees, + left); its total
# turn is -360 (clockwise) and its straights are lengthened or shortened as little as possible
# (least squares) so that it closes exactly.


def turtle_end(segs):
    x = y = th = 0.0
    for seg in segs:
        if seg[0] == "S":
            x += seg[1] * math.cos(th)
            y += seg[1] * math.sin(th)
        else:
            _, r, deg = seg
            sg = 1 if deg > 0 else -1
            cx, cy = x - sg * r * math.sin(th), y + sg * r * math.cos(th)
            th += math.radians(deg)
            x, y = cx + sg * r * math.sin(th), cy - sg * r * math.cos(th)
    return x, y


def close_layout(segs):
    assert abs(sum(s[2] for s in segs if s[0] == "A") + 360) < 1e-9
    gx, gy = turtle_end(segs)
    dirs, th = [], 0.0
    for k, seg in enumerate(segs):
        if seg[0] == "S":
            dirs.append((k, math.cos(th), math.sin(th)))
        else:
            th += math.radians(seg[2])
    a = sum(c * c for _, c, _ in dirs)
    b = sum(c * s for _, c, s in dirs)
    d = sum(s * s for _, _, s in dirs)
    det = a * d - b * b
    l1, l2 = (d * gx - b * gy) / det, (-b * gx + a * gy) / det
    out = [list(s) for s in segs]
    for k, c, s in dirs:
        out[k][1] -= c * l1 + s * l2
        assert out[k][1] > 0, "layout does not close with positive straights"
    return out


def sample_layout(segs, spacing, scale):
    """Points every ~spacing metres (an integer number of them per lap), first point not repeated."""
    segs = [(s[0], s[1] * scale) + tuple(s[2:]) for s in segs]
    seg_len = [s[1] if s[0] == "S" else s[1] * abs(math.radians(s[2])) for s in segs]
    total = sum(seg_len)
    n = round(total / spacing)
    h = total / n
    pts, x, y, th, s0, k = [], 0.0, 0.0, 0.0, 0.0, 0
    for seg, length in zip(segs, seg_len):
        if seg[0] == "A":
            _, r, deg = seg
            sg = 1 if deg > 0 else -1
            cx, cy = x - sg * r * math.sin(th), y + sg * r * math.cos(th)
        while k < n and k * h < s0 + length - 1e-9:
            t = k * h - s0
            if seg[0] == "S":
                pts.append((x + t * math.cos(th), y + t * math.sin(th), k * h))
            else:
                a = th + sg * t / r
                pts.append((cx + sg * r * math.sin(a), cy - sg * r * math.cos(a), k * h))
            k += 1
        if seg[0] == "S":
            x += length * math.cos(th)
            y += length * math.sin(th)
        else:
            th += math.radians(deg)
            x, y = cx + sg * r * math.sin(th), cy - sg * r * math.cos(th)
        s0 += length
    return pts


# A Spa-like full-size circuit: a 20 m hairpin, fast kinks (R 90-200 m), a long straight.
FULL_SIZE = [("S", 1200), ("A", 20, -150), ("S", 800), ("A", 90, 40), ("A", 120, -40),
             ("S", 1100), ("A", 60, -60), ("A", 50, 50), ("S", 900), ("A", 45, -80), ("S", 350),
             ("A", 70, 60), ("S", 250), ("A", 150, -70), ("S", 500), ("A", 40, -60),
             ("A", 100, 30), ("S", 300), ("A", 200, -40), ("S", 300), ("A", 30, -70),
             ("A", 30, 45), ("S", 300), ("A", 80, -15), ("S", 700)]

# A Spielberg-like circuit drawn at full size, written at 1:10 scale (an 18 m hairpin becomes
# 2 m: F1TENTH's scale, where the half-widths are 1.1 m).
TENTH = [("S", 600), ("A", 25, -100), ("S", 700), ("A", 18, -150), ("S", 600), ("A", 30, -60),
         ("A", 40, 50), ("S", 250), ("A", 25, 70), ("S", 250), ("A", 60, 60), ("A", 50, -60),
         ("S", 300), ("A", 35, -80), ("S", 200), ("A", 30, -80), ("A", 80, 30), ("S", 300),
         ("A", 40, -40), ("S", 300)]


def full_size():
    # TUM: ~5 m between points, half-widths of several metres that vary along the track.
    rows = []
    for x, y, s in sample_layout(close_layout(FULL_SIZE), 5.0, 1.0):
        wr = 5.5 + 1.0 * math.sin(2 * math.pi * s / 900.0)
        wl = 6.0 + 0.8 * math.cos(2 * math.pi * s / 1300.0)
        rows.append((x, y, wr, wl))
    return rows


def tenth():
    # F1TENTH: ~0.4 m between points, half-widths 1.1 m.
    return [(x, y, 1.1, 1.1) for x, y, _ in sample_layout(close_layout(TENTH), 0.4, 0.11)]


write("kidney.csv", kidney(), "kidney: closed limacon test track, ~50 m, half-widths 1.1-1.3 m")
write("chicane_open.csv", chicane(), "chicane_open: open test track, 3 m grid, chicane, ~34 m")
write("circuit_7km.csv", full_size(),
      "circuit_7km: closed full-size circuit (TUM convention: first point not repeated), ~7.2 km")
write("circuit_tenth.csv", tenth(),
      "circuit_tenth: closed 1:10 circuit (F1TENTH convention: first point not repeated), ~380 m")
