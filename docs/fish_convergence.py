#!/usr/bin/env python3
"""Mean thrust and input power per period of every fish on the prescribed-gait
fish scenes at three (or more) particle spacings (issue 12, point 4): each
scene runs with its own settings (`tisph run SCENE --standalone --quiet`,
plus `time.end` and `--set`), and each fish's `thrust_mean` and `power_mean`
of `summary.json` `swimming` (whole periods after the first two) go into
`docs/fish_convergence.csv`, with status, steps, CPU seconds and penetrations.
Then, per fish, the relative difference of the two finest spacings and, when
three spacings finished, the Richardson estimate and its observed order.

    cargo build --release && python3 docs/fish_convergence.py [scene ...] [--reuse] \
        [--jobs 2] [--dx 0.04 0.02 0.0125]

(the scenes first: --dx takes every number after it).

With --jobs > 1 the runs go side by side, one thread each (CPU seconds are
per run either way). Standard library only.
"""

import argparse
import csv
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from free_swim_convergence import richardson
from scene_runs import REPO, TISPH, run_scene

SCENES = ["fish_single", "leech_single", "fish_pair", "fish_four_aligned", "fish_four_staggered"]


def run(tisph, out, scene, dx, end, sets, reuse, threads):
    """One run into `out`; its summary (None if the run left none)."""
    overrides = [f"resolution.dx={dx}", f"time.end={end}", "output.frames=0", "output.png=false"]
    return run_scene(tisph, scene, out, overrides + sets, reuse, threads)


def relative(a, b):
    return abs(a - b) / abs(b) if a is not None and b not in (None, 0) else None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenes", nargs="*", default=SCENES)
    p.add_argument("--tisph", type=Path, default=TISPH)
    p.add_argument("--out", type=Path, default=REPO / "out" / "fish_convergence")
    p.add_argument("--dx", type=float, nargs="+", default=[0.04, 0.02, 0.0125])
    p.add_argument("--end", type=float, default=10.0, help="end time (10 periods of a T = 1 fish)")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--reuse", action="store_true", help="take a run whose summary.json is already in --out")
    p.add_argument("--csv", type=Path, default=REPO / "docs" / "fish_convergence.csv")
    args = p.parse_args()
    cases = [(scene, dx) for scene in args.scenes for dx in args.dx]
    threads = 1 if args.jobs > 1 else None
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        summaries = list(pool.map(
            lambda c: run(args.tisph, args.out / f"{c[0]}_dx{c[1]:.4g}", c[0], c[1], args.end,
                          args.set, args.reuse, threads), cases))
    rows = []
    for (scene, dx), s in zip(cases, summaries):
        if s is None:
            rows.append({"scene": scene, "dx": dx, "status": "no summary (see the command above)"})
            continue
        base = {"scene": scene, "scheme": s["scheme"], "dx": dx, "fluid_particles": s["particles"]["fluid"],
                "steps": s["steps"], "t_end": round(s["t_end"], 4), "cpu_seconds": round(s["cpu_seconds"], 1),
                "status": s["status"], "max_penetrations": s["max_penetrations"]}
        for fish in s.get("swimming", []):
            rows.append(dict(base, body=fish["body"], periods=fish["periods"],
                             thrust_mean=fish["thrust_mean"], power_mean=fish["power_mean"]))
    keys = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    # Rows of (scene, dx) not run this time stay in the table.
    ran = {(scene, dx) for scene, dx in cases}
    kept = []
    if args.csv.exists():
        with open(args.csv) as f:
            kept = [r for r in csv.DictReader(f) if (r["scene"], float(r["dx"])) not in ran]
        keys += [k for r in kept for k in r if k not in keys]
    with open(args.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(kept)
        w.writerows({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
    print(f"wrote {args.csv}", file=sys.stderr)

    # Runs go scene by scene, each in the order of --dx (put the longest first
    # with --jobs); the tables go from the coarsest spacing to the finest.
    ladder_dx = sorted(args.dx, reverse=True)
    print("| scene | dx | fluid particles | steps | t reached | CPU s | max penetrations | status |")
    print("|---|---|---|---|---|---|---|---|")
    seen = set()
    for r in sorted(rows, key=lambda r: (args.scenes.index(r["scene"]), -r["dx"])):
        if (r["scene"], r["dx"]) in seen:
            continue
        seen.add((r["scene"], r["dx"]))
        if "steps" not in r:
            print(f"| {r['scene']} | {r['dx']:g} | – | – | – | – | – | {r['status']} |")
            continue
        print(f"| {r['scene']} | {r['dx']:g} | {r['fluid_particles']} | {r['steps']} | {r['t_end']} | "
              f"{r['cpu_seconds']} | {r['max_penetrations']} | {r['status'][:48]} |")
    print()
    print("| scene | fish | quantity | " + " | ".join(f"dx {dx:g}" for dx in ladder_dx)
          + " | finest two apart | Richardson (order) |")
    print("|---|---|---|" + "---|" * len(ladder_dx) + "---|---|")
    bodies = []
    for r in rows:
        if "body" in r and (r["scene"], r["body"]) not in bodies:
            bodies.append((r["scene"], r["body"]))
    for scene, body in bodies:
        ladder = {r["dx"]: r for r in rows if r["scene"] == scene and r.get("body") == body}
        for key in ("thrust_mean", "power_mean"):
            cells, values = [], []
            for dx in ladder_dx:
                r = ladder.get(dx)
                ok = r is not None and r["status"] == "ok" and r[key] is not None
                cells.append(f"{r[key]:.4f}" if ok else (r["status"][:24] if r else "–"))
                values.append(r[key] if ok else None)
            # The two (three) finest spacings of the ladder, all finished.
            apart = relative(values[-2], values[-1]) if len(values) >= 2 and None not in values[-2:] else None
            estimate = "–"
            if len(values) >= 3 and None not in values[-3:]:
                value, order = richardson(ladder_dx[-3:], values[-3:])
                if value is not None:
                    estimate = f"{value:.4f} ({order:.2f})"
            print(f"| {scene} | {body} | {key} | " + " | ".join(cells)
                  + f" | {'–' if apart is None else f'{100 * apart:.1f} %'} | {estimate} |")


if __name__ == "__main__":
    main()
