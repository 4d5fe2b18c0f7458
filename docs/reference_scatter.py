#!/usr/bin/env python3
"""The scatter of C_D about its running mean (summary.json
`scatter_about_running_mean`: the RMS of C_D about its mean over t_R ± 1/2,
for t_R >= 1, over the mean) of Koumoutsakos & Leonard's own curves in
data/, over t_R from 1 to 4 (where `moving_cylinder_re1000` ends) and to
6 (where `cylinder_start` ends; a run's figure takes every t_R >= 1 it
reaches): what a started cylinder's physical drag history gives on the
measure, the floor a run's noise is read against.

    python3 docs/reference_scatter.py

The digitised curves are sampled every 0.01 in t_R by linear
interpolation; their digitisation (~1-2 % in both axes, data/README.md)
adds to the figure, so it bounds the physical one from above. Standard
library only.
"""
import bisect
import csv
from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "data"
START = 1.0
ENDS = (4.0, 6.0)
STEP = 0.01


def curve(reynolds):
    path = DATA / f"koumoutsakos_leonard1995_cd_Re{reynolds}.csv"
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    header = rows[0]
    t, cd = header.index("t_R"), header.index("Cd")
    return [(float(r[t]), float(r[cd])) for r in rows[1:]]


def scatter(points, end):
    times = [p[0] for p in points]

    def at(t):
        i = min(max(bisect.bisect_left(times, t), 1), len(points) - 1)
        (t0, c0), (t1, c1) = points[i - 1], points[i]
        return c0 + (c1 - c0) * (t - t0) / (t1 - t0)

    end = min(end, times[-1])
    count = int(round((end - START) / STEP)) + 1
    samples = [(START + k * STEP, at(START + k * STEP)) for k in range(count)]
    mean = sum(c for _, c in samples) / len(samples)
    deviations = 0.0
    for t, c in samples:
        near = [d for s, d in samples if abs(s - t) <= 0.5]
        deviations += (c - sum(near) / len(near)) ** 2
    return (deviations / len(samples)) ** 0.5 / abs(mean), end


def main():
    print("| Re | " + " | ".join(f"t_R 1–{e:g}" for e in ENDS) + " |")
    print("|---|" + "---|" * len(ENDS))
    for reynolds in (40, 550, 3000, 9500):
        points = curve(reynolds)
        cells = []
        for end in ENDS:
            value, reached = scatter(points, end)
            cells.append(f"{100 * value:.2f} %" + ("" if reached == end else f" (to {reached:.2f})"))
        print(f"| {reynolds} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
