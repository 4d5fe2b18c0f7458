#!/usr/bin/env python3
"""The refinement table of the README (section "Forces on a body"): every
scene with a body, on isph-fem and on wcsph, at its default dx, half and a
quarter of it (FACTORS: fewer where the quarter does not fit the machine).
The coarser spacings run to t = 1 or for about 15 steps of the scheme's CFL
limit, whichever is longer (never past the scene's end); the finest runs for
about 15 steps (its cost grows as dx^-3 to t = 1). Writes
docs/refinement.csv (the rows of the scenes not named on the command line
stay as they were) and prints the table.

    cargo build --release && python3 docs/refinement.py [--reuse] [--schemes isph-fem,wcsph] \
        [--tisph PATH] [scene ...]

(--schemes: only these schemes' rows are run; the others stay as they were.
--tisph: the binary, target/release/tisph by default.)

Standard library only (tomllib: Python >= 3.11).
"""
import argparse
import csv
import sys
import tomllib
from pathlib import Path

from scene_runs import REPO as ROOT, TISPH, run_scene

OUT = ROOT / "out" / "refinement"
SCENES = [
    "moving_cylinder_re1000",
    "moving_block_re1000",
    "cylinder_start",
    "cylinder_oscillating",
    "fish_single",
    "leech_single",
    "fish_pair",
    "fish_four_aligned",
    "fish_four_staggered",
    "fish_free_swim",
]
SCHEMES = ["isph-fem", "wcsph"]
# The spacings of each scene over its dx: dx, dx/2 and dx/4, but for
# cylinder_start, whose default is D/50 (598 000 fluid particles): dx/4 is
# 9.6 million particles, beyond this machine's 23 GB; its finest is dx/2.
FACTORS = {"cylinder_start": (1, 2)}


def step_estimate(config, scheme, dx):
    """The CFL limit of the step, from the scene's velocity scale."""
    solver = config["solver"]
    h = solver["h_over_dx"] * dx
    u = config["fluid"]["velocity_scale"]
    speed = u * (1.0 + solver["sound_speed_factor"]) if scheme == "wcsph" else u
    return solver["cfl"] * h / speed


def scheme_list(text):
    """--schemes: a comma-separated list of known schemes."""
    schemes = text.split(",")
    unknown = [s for s in schemes if s not in SCHEMES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown scheme(s) {unknown}; known: {SCHEMES}")
    return schemes


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenes", nargs="*", default=SCENES)
    p.add_argument("--reuse", action="store_true", help="take a run whose summary.json is already in its directory")
    p.add_argument("--schemes", type=scheme_list, default=SCHEMES)
    p.add_argument("--tisph", type=Path, default=TISPH)
    args = p.parse_args()
    scenes, schemes, reuse, tisph = args.scenes, args.schemes, args.reuse, args.tisph
    rows = []
    for scene in scenes:
        config = tomllib.loads((ROOT / "configs" / f"{scene}.toml").read_text())
        dx0 = config["resolution"]["dx"]
        for scheme in schemes:
            factors = FACTORS.get(scene, (1, 2, 4))
            for factor in factors:
                dx = dx0 / factor
                fifteen = 15 * step_estimate(config, scheme, dx)
                finest = factor == factors[-1]
                end = min(config["time"]["end"], fifteen if finest else max(1.0, fifteen))
                label = f"{scene}_{scheme}_dx{dx:g}_t{end:.4g}"
                sets = [f"solver.scheme={scheme}", f"resolution.dx={dx!r}",
                        f"time.end={end!r}", "output.png=false"]
                s = run_scene(tisph, scene, OUT / label, sets, reuse)
                if s is None:
                    rows.append(dict(scene=scene, scheme=scheme, dx=dx, status="no summary"))
                    continue
                rows.append(dict(
                    scene=scene, scheme=scheme, dx=dx, t_end=round(end, 6),
                    particles=s["particles"]["fluid"], steps=s["steps"],
                    t_reached=round(s["steps"] and s["t_end"], 6),
                    max_penetrations=s["max_penetrations"],
                    cpu_s=round(s["cpu_seconds"], 1), status=s["status"][:70]))
    target = ROOT / "docs" / "refinement.csv"
    keys = ["scene", "scheme", "dx", "t_end", "particles", "steps", "t_reached",
            "max_penetrations", "cpu_s", "status"]
    # The rows of the scenes and schemes not run this time stay as they were.
    if target.exists():
        with open(target, newline="") as f:
            kept = [r for r in csv.DictReader(f)
                    if r["scene"] not in scenes or r["scheme"] not in schemes]
        order = {name: i for i, name in enumerate(SCENES)}
        rank = {name: i for i, name in enumerate(SCHEMES)}
        rows = sorted(kept + rows, key=lambda r: (order.get(r["scene"], len(order)),
                                                  rank.get(r["scheme"], len(rank)),
                                                  -float(r["dx"])))
    with open(target, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    print("| scene | scheme | dx | particles | steps | t reached | max penetrations | CPU s | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(r.get(k, "")) for k in
                                ["scene", "scheme", "dx", "particles", "steps", "t_reached",
                                 "max_penetrations", "cpu_s", "status"]) + " |")
    print(f"wrote {target}", file=sys.stderr)


if __name__ == "__main__":
    main()
