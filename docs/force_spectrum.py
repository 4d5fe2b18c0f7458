#!/usr/bin/env python3
"""Where the noise of a translating body's drag lies in frequency (README,
"Forces on a body"): for each run directory given, C_D(t) of its drag.csv
over t_R >= 1, resampled at the run's median step, less a quartic fit
(the physical trend), Hann-windowed; its power spectrum summed in bands of
f dx / U (f in 1 / time unit, so that f dx / U is how often the signal turns
over per spacing of travel; U = t_R R / t from the last row of drag.csv,
R half the frontal width of summary.json, a body at constant speed).
Prints one row per run: the share of the noise power in each band (of the
whole one-sided spectrum, so the shares need not add up to 1 when power
lies outside the bands; the quartic trend also removes most of the lowest
band in a short record), and the lag-1 autocorrelation of the detrended
signal, per resampled step (not comparable across steps of different Δt).
With `--phase P,...` (periods in dx) it adds, per period, the share of the
detrended signal's variance explained by the body's travel U t modulo that
period (four harmonics of the phase, least squares): whether the noise is
locked to where the body sits on the fixed FEM grid (elements of
`pressure.element_size_over_dx` dx) or on the particle lattice (1 dx).
Nine fitted parameters explain about 9 / N of pure noise's variance by
chance (N resampled steps).

    python3 docs/force_spectrum.py out/forces_study/moving_cylinder out/forces_study/tau_start_D40_time0.0314
    python3 docs/force_spectrum.py --bands 0.35-0.45,0.45-0.55,0.55-0.65,0.85-0.95,0.95-1.05,1.05-1.15 RUN...
    python3 docs/force_spectrum.py --phase 2,1 RUN...

Standard library only (a direct DFT: a few thousand samples at most).
"""
import cmath
import csv
import json
import math
import sys
from pathlib import Path

BANDS = [(0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.0), (1.0, 1.5), (1.5, 2.5), (2.5, 5.0)]


def least_squares_residual(columns, y):
    """y less its least-squares fit by the given basis columns (normal
    equations, Gaussian elimination with partial pivoting)."""
    n = len(columns)
    a = [[sum(p * q for p, q in zip(columns[i], columns[j])) for j in range(n)] for i in range(n)]
    b = [sum(p * v for p, v in zip(columns[i], y)) for i in range(n)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(a[r][c]))
        a[c], a[p], b[c], b[p] = a[p], a[c], b[p], b[c]
        for r in range(c + 1, n):
            f = a[r][c] / a[c][c]
            for k in range(c, n):
                a[r][k] -= f * a[c][k]
            b[r] -= f * b[c]
    coef = [0.0] * n
    for c in reversed(range(n)):
        coef[c] = (b[c] - sum(a[c][k] * coef[k] for k in range(c + 1, n))) / a[c][c]
    return [v - sum(coef[i] * col[k] for i, col in enumerate(columns)) for k, v in enumerate(y)]


def polyfit_residual(t, y, degree=4):
    """y less its least-squares polynomial of `degree` in t (t scaled to
    [-1, 1])."""
    lo, hi = t[0], t[-1]
    s = [2.0 * (x - lo) / (hi - lo) - 1.0 for x in t]
    return least_squares_residual([[x ** i for x in s] for i in range(degree + 1)], y)


def phase_share(t, y, speed, period, harmonics=4):
    """The share of the variance of y (detrended, zero mean) that the body's
    travel U t modulo `period` explains: a fit by the first `harmonics`
    sines and cosines of that phase (the phase's origin does not matter)."""
    phase = [2 * math.pi * ((speed * x) % period) / period for x in t]
    columns = [[1.0] * len(t)]
    for k in range(1, harmonics + 1):
        columns += [[math.sin(k * p) for p in phase], [math.cos(k * p) for p in phase]]
    rest = least_squares_residual(columns, y)
    return 1.0 - sum(r * r for r in rest) / sum(v * v for v in y)


def spectrum(run, bands, phases):
    summary = json.loads((run / "summary.json").read_text())
    dx = summary["dx"]
    rows = list(csv.DictReader(open(run / "drag.csv")))
    t = [float(r["t"]) for r in rows]
    t_r = [float(r["t_r"]) for r in rows]
    cd = [float(r["cd"]) for r in rows]
    # U = t_R R / t, R half the frontal width.
    radius = 0.5 * summary["drag"][0]["frontal_width"]
    speed = t_r[-1] * radius / t[-1]
    keep = [i for i in range(len(t)) if t_r[i] >= 1.0]
    t, cd = [t[i] for i in keep], [cd[i] for i in keep]
    steps = sorted(b - a for a, b in zip(t, t[1:]))
    dt = steps[len(steps) // 2]
    n = int((t[-1] - t[0]) / dt)
    grid = [t[0] + k * dt for k in range(n)]
    sampled, j = [], 0
    for x in grid:
        while t[j + 1] < x:
            j += 1
        w = (x - t[j]) / (t[j + 1] - t[j])
        sampled.append(cd[j] + w * (cd[j + 1] - cd[j]))
    y = polyfit_residual(grid, sampled)
    lag1 = sum(a * b for a, b in zip(y, y[1:])) / sum(a * a for a in y)
    window = [0.5 - 0.5 * math.cos(2 * math.pi * k / (n - 1)) for k in range(n)]
    yw = [a * w for a, w in zip(y, window)]
    power = []
    for m in range(n // 2 + 1):
        z = sum(v * cmath.exp(-2j * math.pi * m * k / n) for k, v in enumerate(yw))
        power.append((m / (n * dt) * dx / speed, abs(z) ** 2))
    total = sum(p for _, p in power)
    shares = [sum(p for f, p in power if lo <= f < hi) / total for lo, hi in bands]
    explained = [phase_share(grid, y, speed, period * dx) for period in phases]
    return dx, speed, dt, shares, lag1, explained


def main():
    args = sys.argv[1:]
    bands, phases = BANDS, []
    while args[:1] in (["--bands"], ["--phase"]) and len(args) > 1:
        if args[0] == "--bands":
            bands = [tuple(float(x) for x in b.split("-")) for b in args[1].split(",")]
        else:
            phases = [float(x) for x in args[1].split(",")]
        args = args[2:]
    runs = [Path(a) for a in args]
    if not runs:
        raise SystemExit(__doc__)
    head = " | ".join(f"{lo:g}–{hi:g}" for lo, hi in bands)
    phase_head = "".join(f" travel mod {p:g} dx |" for p in phases)
    print(f"| run | dx | U | Δt | {head} (f dx/U) | lag-1 autocorrelation |{phase_head}")
    print("|---|---|---|---|" + "---|" * (len(bands) + 1 + len(phases)))
    for run in runs:
        dx, speed, dt, shares, lag1, explained = spectrum(run, bands, phases)
        cells = " | ".join(f"{s:.2f}" for s in shares)
        phase_cells = "".join(f" {e:.3f} |" for e in explained)
        print(f"| {run.name} | {dx:g} | {speed:g} | {dt:.3g} | {cells} | {lag1:.2f} |{phase_cells}")


if __name__ == "__main__":
    main()
