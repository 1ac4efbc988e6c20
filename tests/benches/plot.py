"""Solve time against the number of loops, from the output of `cargo bench --bench solve`
(criterion's estimates under target/criterion/scale_*/), as an SVG (log-log, medians with the
confidence interval of the median as error bars).
  usage: python3 tests/benches/plot.py [CRITERION_DIR] [OUT.svg]
  default: target/criterion -> tests/benches/scale.svg"""
import json
import math
import os
import sys

src = sys.argv[1] if len(sys.argv) > 1 else "target/criterion"
out = sys.argv[2] if len(sys.argv) > 2 else "tests/benches/scale.svg"
series = {}
for kind, colour in (("chain", "#c0392b"), ("independent", "#2471a3")):
    points = []
    base = os.path.join(src, f"scale_{kind}")  # criterion writes group "scale/chain" as scale_chain
    for n in (1, 10, 100, 1000, 10000):
        f = os.path.join(base, str(n), "new", "estimates.json")
        if os.path.exists(f):
            m = json.load(open(f))["median"]
            ci = m["confidence_interval"]
            points.append((n, m["point_estimate"], ci["lower_bound"], ci["upper_bound"]))
    if points:
        series[kind] = (colour, points)
if not series:
    sys.exit(f"no scale results under {src}/scale_*: run `cargo bench --bench solve -- scale` first")

W, H, L, R, T, B = 640, 420, 80, 20, 30, 60
xs = [p[0] for _, ps in series.values() for p in ps]
ys = [v for _, ps in series.values() for p in ps for v in p[1:]]
x0, x1 = math.log10(min(xs)), math.log10(max(xs))
y0, y1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
X = lambda n: L + (math.log10(n) - x0) / max(x1 - x0, 1e-9) * (W - L - R)
Y = lambda ns: H - B - (math.log10(ns) - y0) / (y1 - y0) * (H - T - B)
units = [(1e9, "s"), (1e6, "ms"), (1e3, "µs"), (1, "ns")]
label = lambda ns: next(f"{ns / u:g} {name}" for u, name in units if ns >= u)
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<text x="{W / 2}" y="18" text-anchor="middle" font-size="14">reassembly: Table 2 change in every loop, q free (median)</text>']
for e in range(y0, y1 + 1):
    y = Y(10 ** e)
    svg.append(f'<line x1="{L}" y1="{y:.1f}" x2="{W - R}" y2="{y:.1f}" stroke="#ddd"/>')
    svg.append(f'<text x="{L - 6}" y="{y + 4:.1f}" text-anchor="end">{label(10 ** e)}</text>')
for n in sorted(set(xs)):
    x = X(n)
    svg.append(f'<line x1="{x:.1f}" y1="{T}" x2="{x:.1f}" y2="{H - B}" stroke="#ddd"/>')
    svg.append(f'<text x="{x:.1f}" y="{H - B + 16}" text-anchor="middle">{n}</text>')
svg.append(f'<text x="{(L + W - R) / 2}" y="{H - 20}" text-anchor="middle">loops N</text>')
for i, (kind, (colour, ps)) in enumerate(series.items()):
    path = " ".join(f"{'M' if j == 0 else 'L'}{X(n):.1f},{Y(m):.1f}" for j, (n, m, _, _) in enumerate(ps))
    svg.append(f'<path d="{path}" fill="none" stroke="{colour}" stroke-width="2"/>')
    for n, m, lo, hi in ps:
        svg.append(f'<circle cx="{X(n):.1f}" cy="{Y(m):.1f}" r="3.5" fill="{colour}"/>')
        svg.append(f'<line x1="{X(n):.1f}" y1="{Y(lo):.1f}" x2="{X(n):.1f}" y2="{Y(hi):.1f}" stroke="{colour}"/>')
    svg.append(f'<text x="{L + 12}" y="{T + 18 + 16 * i}" fill="{colour}">{kind}</text>')
# Slope 1 through the first chain point: linear growth for reference.
n0, m0 = series.get("chain", next(iter(series.values())))[1][0][:2]
svg.append(f'<path d="M{X(n0):.1f},{Y(m0):.1f} L{X(max(xs)):.1f},{Y(m0 * max(xs) / n0):.1f}" stroke="#888" stroke-dasharray="4 3" fill="none"/>')
svg.append(f'<text x="{L + 12}" y="{T + 18 + 16 * len(series)}" fill="#888">N^1 (dashed)</text>')
svg.append("</svg>")
open(out, "w").write("\n".join(svg) + "\n")
print(f"wrote {out}")
