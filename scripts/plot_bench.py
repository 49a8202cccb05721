#!/usr/bin/env python3
"""SVG figure of `rapid bench --solver ...` results (scripts/bench_solvers.sh): the median time
per solve of each solver on the same problems, against the agent count N (horizon 5) and against
the horizon T (one line per N and solver), log scale, with issue 14's targets for the new solver
as open circles. Standard library only.

    scripts/plot_bench.py --agents bench_agents.json --horizons bench_horizon_*.json --svg out.svg
"""
import argparse
import json
import math

COLOURS = {"ipm": "#1f77b4", "ipopt": "#d62728"}
DASHES = {2: "", 5: "6,3", 10: "2,3"}
# Issue 14's targets for the new solver (median ms): by N at T = 5, by (N, T).
TARGETS_N = {2: 0.5, 5: 2.0, 10: 5.0, 20: 12.0}
TARGETS_T = {(2, 5): 0.5, (5, 5): 2.0, (10, 5): 5.0, (2, 20): 2.0, (5, 20): 6.0, (10, 20): 15.0}


def medians(doc):
    """(solver, N) -> median per-solve ms; plus the horizon."""
    out = {}
    for r in doc["results"]:
        for s in r.get("solvers", []):
            out[(s["solver"], r["agents"])] = s["solve_ms"]["median"]
    return out, doc["options"]["horizon"]


class Panel:
    def __init__(self, x0, y0, w, h, xs, ylo, yhi, xlabel, title):
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlo, self.xhi = min(xs), max(xs)
        self.ylo, self.yhi = math.log10(ylo), math.log10(yhi)
        self.parts = []
        self.parts.append(f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" '
                          'stroke="#888"/>')
        self.parts.append(f'<text x="{x0 + w / 2}" y="{y0 - 10}" text-anchor="middle" '
                          f'font-size="14">{title}</text>')
        self.parts.append(f'<text x="{x0 + w / 2}" y="{y0 + h + 36}" text-anchor="middle" '
                          f'font-size="12">{xlabel}</text>')
        for x in xs:
            px = self.px(x)
            self.parts.append(f'<line x1="{px}" y1="{y0 + h}" x2="{px}" y2="{y0 + h + 4}" '
                              'stroke="#888"/>')
            self.parts.append(f'<text x="{px}" y="{y0 + h + 18}" text-anchor="middle" '
                              f'font-size="11">{x}</text>')
        e = math.floor(self.ylo)
        while e <= self.yhi:
            for m in (1, 2, 5):
                v = m * 10 ** e
                if math.log10(v) < self.ylo - 1e-9 or math.log10(v) > self.yhi + 1e-9:
                    continue
                py = self.py(v)
                self.parts.append(f'<line x1="{x0}" y1="{py}" x2="{x0 + w}" y2="{py}" '
                                  'stroke="#eee"/>')
                self.parts.append(f'<text x="{x0 - 6}" y="{py + 4}" text-anchor="end" '
                                  f'font-size="11">{v:g}</text>')
            e += 1
        self.parts.append(f'<text x="{x0 - 44}" y="{y0 + h / 2}" font-size="12" '
                          f'transform="rotate(-90 {x0 - 44} {y0 + h / 2})" text-anchor="middle">'
                          'median time per solve [ms]</text>')

    def px(self, x):
        if self.xhi == self.xlo:
            return self.x0 + self.w / 2
        return self.x0 + (x - self.xlo) / (self.xhi - self.xlo) * self.w

    def py(self, v):
        return self.y0 + self.h - (math.log10(v) - self.ylo) / (self.yhi - self.ylo) * self.h

    def line(self, pts, colour, dash, label):
        pts = sorted(pts)
        d = " ".join(f"{self.px(x):.1f},{self.py(y):.1f}" for x, y in pts)
        self.parts.append(f'<polyline points="{d}" fill="none" stroke="{colour}" '
                          f'stroke-width="2" stroke-dasharray="{dash}"><title>{label}</title>'
                          '</polyline>')
        for x, y in pts:
            self.parts.append(f'<circle cx="{self.px(x):.1f}" cy="{self.py(y):.1f}" r="3" '
                              f'fill="{colour}"><title>{label}: {y:.3g} ms</title></circle>')

    def target(self, x, y):
        self.parts.append(f'<circle cx="{self.px(x):.1f}" cy="{self.py(y):.1f}" r="6" '
                          f'fill="none" stroke="#1f77b4" stroke-width="1.5">'
                          f'<title>target {y:g} ms</title></circle>')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agents", required=True, help="bench JSON over agent counts (one horizon)")
    ap.add_argument("--horizons", nargs="+", required=True, help="bench JSONs, one per horizon")
    ap.add_argument("--svg", required=True)
    ap.add_argument("--table", action="store_true", help="also print a Markdown table")
    args = ap.parse_args()

    with open(args.agents) as f:
        by_n, t_agents = medians(json.load(f))
    by_t = {}
    for path in args.horizons:
        with open(path) as f:
            m, t = medians(json.load(f))
        for (solver, n), v in m.items():
            by_t[(solver, n, t)] = v
    solvers = sorted({s for s, _ in by_n} | {s for s, _, _ in by_t})
    values = list(by_n.values()) + list(by_t.values()) + list(TARGETS_N.values())
    ylo = 10 ** math.floor(math.log10(min(values)))
    yhi = 10 ** math.ceil(math.log10(max(values)))

    ns = sorted({n for _, n in by_n})
    ts = sorted({t for _, _, t in by_t})
    left = Panel(80, 50, 380, 300, ns, ylo, yhi, "agents N",
                 f"against N (horizon {t_agents})")
    right = Panel(560, 50, 380, 300, ts, ylo, yhi, "horizon T [steps]",
                  "against T (N = " + ", ".join(str(n) for n in sorted({n for _, n, _ in by_t}))
                  + ")")
    for s in solvers:
        left.line([(n, v) for (ss, n), v in by_n.items() if ss == s], COLOURS.get(s, "#444"), "",
                  s)
        for n in sorted({n for ss, n, _ in by_t if ss == s}):
            right.line([(t, v) for (ss, nn, t), v in by_t.items() if ss == s and nn == n],
                       COLOURS.get(s, "#444"), DASHES.get(n, "1,1"), f"{s}, N = {n}")
    if t_agents == 5:
        for n, v in TARGETS_N.items():
            if n in ns:
                left.target(n, v)
    for (n, t), v in TARGETS_T.items():
        if t in ts and any(nn == n for _, nn, _ in by_t):
            right.target(t, v)

    legend = []
    y = 400
    for k, s in enumerate(solvers):
        x = 80 + 160 * k
        legend.append(f'<line x1="{x}" y1="{y}" x2="{x + 30}" y2="{y}" '
                      f'stroke="{COLOURS.get(s, "#444")}" stroke-width="2"/>')
        legend.append(f'<text x="{x + 36}" y="{y + 4}" font-size="12">{s}</text>')
    x = 80 + 160 * len(solvers)
    for k, (n, dash) in enumerate(sorted(DASHES.items())):
        legend.append(f'<line x1="{x + 130 * k}" y1="{y}" x2="{x + 130 * k + 30}" y2="{y}" '
                      f'stroke="#444" stroke-width="2" stroke-dasharray="{dash}"/>')
        legend.append(f'<text x="{x + 130 * k + 36}" y="{y + 4}" font-size="12">N = {n} (right)'
                      '</text>')
    legend.append(f'<circle cx="{x + 400}" cy="{y}" r="6" fill="none" stroke="#1f77b4"/>')
    legend.append(f'<text x="{x + 412}" y="{y + 4}" font-size="12">target (ipm)</text>')
    svg = ['<svg xmlns="http://www.w3.org/2000/svg" width="1000" height="430" '
           'font-family="sans-serif">', '<rect width="100%" height="100%" fill="white"/>']
    svg += left.parts + right.parts + legend + ["</svg>"]
    with open(args.svg, "w") as f:
        f.write("\n".join(svg) + "\n")
    if args.table:
        table([args.agents] + [p for p in args.horizons if p != args.agents])


def table(paths):
    """Markdown rows: per (N, T) both solvers' per-solve figures on the same problems."""
    print("| N | T | ipm median / p90 / p99 [ms] | ipm iterations median / p90 | ipm per "
          "iteration [us] | Ipopt median / p90 / p99 [ms] | Ipopt iterations median / p90 | "
          "Ipopt per iteration [us] | Ipopt / ipm (medians) | ipm converged | target (ipm "
          "median) |")
    print("|" + " --- |" * 11)
    seen = set()
    for path in paths:
        with open(path) as f:
            doc = json.load(f)
        t = doc["options"]["horizon"]
        for r in doc["results"]:
            key = (r["agents"], t)
            if key in seen:
                continue
            seen.add(key)
            by = {s["solver"]: s for s in r.get("solvers", [])}
            if "ipm" not in by or "ipopt" not in by:
                continue
            a, b = by["ipm"], by["ipopt"]

            def f3(s):
                m = s["solve_ms"]
                return f"{m['median']:.2f} / {m['p90']:.2f} / {m['p99']:.2f}"

            def it(s):
                return f"{s['iterations']['median']:.0f} / {s['iterations']['p90']:.0f}"
            target = TARGETS_N.get(key[0]) if t == 5 else TARGETS_T.get(key)
            met = "-" if target is None else (
                f"{target:g} ({'met' if a['solve_ms']['median'] <= target else 'missed'})")
            ratio = b["solve_ms"]["median"] / a["solve_ms"]["median"]
            print(f"| {key[0]} | {t} | {f3(a)} | {it(a)} | {1000 * a['per_iteration_ms']:.0f} | "
                  f"{f3(b)} | {it(b)} | {1000 * b['per_iteration_ms']:.0f} | {ratio:.1f} | "
                  f"{a['converged']}/{a['solves']} | {met} |")


if __name__ == "__main__":
    main()
