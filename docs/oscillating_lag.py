#!/usr/bin/env python3
"""How far the force on `cylinder_oscillating` can lag the motion, from the
fits of docs/forces_study.csv (README, "Forces on a body").

    python3 docs/oscillating_lag.py [--csv OUT]

On a sinusoid x = x0 + A(1 - cos wt) the lagged model
-m_a a(t - tau) - c u(t - tau) cannot be fitted: a(t - tau) =
cos(w tau) a(t) + w sin(w tau) u(t), the same two functions, so tau trades
against c. In complex amplitudes the fit F = -m a - c' u + F0 gives
c' + i w m = (c + i w m_a) exp(-i w tau): a lag turns part of the inertial
force into an apparent damping. If the lag-free damping c is not negative
(the scheme adds no energy to the flow; over whole periods of a settled,
linear, single-harmonic response), the fitted c' and m bound a lag:

    tan(w tau) <= c' / (w m),      m = C_a rho pi R^2 (the fitted C_a).

A force that leads the motion lowers c', which a lag-free damping of
unknown size could hide: the bound is one-sided. If the lag-free damping
is at least the Stokes layer's of the unbounded cylinder,
c_S = 4 pi rho R sqrt(w nu / 2) (the leading term of Wang 1968, J. Fluid
Mech. 32: C_d = 3 pi^3 / (2 KC) (pi beta)^(-1/2), |u|u linearised as
(8 / 3 pi) U u), the bound tightens to tan(w tau) <= (c' - c_S) / (w m).
Standard library only; the scene's radius, period, density and viscosity
are read from configs/cylinder_oscillating.toml.
"""
import argparse
import csv
import math
import sys
import tomllib
from pathlib import Path

from scene_runs import REPO as ROOT

SCENE = "cylinder_oscillating"


def scene_constants():
    """(R, T, rho, nu, end) of the scene's defaults."""
    with open(ROOT / "configs" / f"{SCENE}.toml", "rb") as f:
        scene = tomllib.load(f)
    body = scene["bodies"][0]
    fluid = scene["fluid"]
    nu = fluid["velocity_scale"] * fluid["length_scale"] / fluid["reynolds"]
    return body["radius"], body["period"], fluid["density"], nu, scene["time"]["end"]


def lag(damping, mass, omega):
    """The lag whose apparent damping is `damping`: tan(w tau) = damping / (w m)."""
    return math.atan2(damping, mass * omega) / omega


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--csv", type=Path, help="also write the table here")
    args = parser.parse_args()
    radius, period, rho, nu, end = scene_constants()
    omega = 2.0 * math.pi / period
    c_stokes = 4.0 * math.pi * rho * radius * math.sqrt(omega * nu / 2.0)
    rows = []
    with open(ROOT / "docs" / "forces_study.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row["scene"] != SCENE or row["status"] != "ok":
                continue
            sets = dict(s.split("=", 1) for s in row["sets"].split())
            steps = int(row["steps"])
            dt = float(sets.get("time.end", end)) / steps
            c, ca = float(row["damping"]), float(row["ca"])
            mass = ca * rho * math.pi * radius**2
            rows.append({
                "case": row["case"],
                "sets": row["sets"] or "defaults",
                "dx": row["dx"],
                "steps": steps,
                "dt_over_period": dt / period,
                "damping": c,
                "ca": ca,
                "lag_bound_over_period": lag(c, mass, omega) / period,
                "lag_bound_above_stokes_over_period": lag(c - c_stokes, mass, omega) / period,
            })
    print(f"{SCENE}: R = {radius}, T = {period:.4f}, nu = {nu:.3g}; "
          f"Stokes-layer damping of the unbounded cylinder c_S = {c_stokes:.4f}")
    print("| case | settings | dx | steps | Δt/T | damping c | C_a "
          "| lag bound τ/T | bound above c_S |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['sets']} | {r['dx']} | {r['steps']} "
              f"| {100 * r['dt_over_period']:.2f} % | {r['damping']:.3f} | {r['ca']:.3f} "
              f"| {100 * r['lag_bound_over_period']:.2f} % "
              f"| {100 * r['lag_bound_above_stokes_over_period']:.2f} % |")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
