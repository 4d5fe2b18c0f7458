#!/usr/bin/env python3
"""What schooling changes: each fish of a multi-fish scene against the same
fish alone, at the same gait, resolution and settings.

For every scene named, runs the scene and, for each of its fish, a solo
scene made from the same file with that fish's [[bodies]] table alone (same
tank, same place, same gait), all with the same --set overrides, one after
the other (`tisph run FILE --standalone --quiet`, the scene's own settings:
isph-fem with its body passes). From each run's
`summary.json` `swimming` (the whole periods after the first two) and
`swimming_periods.csv` (the standard error over those periods) it writes
`schooling.csv` and the chart `schooling.png`.

    python3 docs/schooling.py --tisph target/release/tisph --out out/schooling \
        --dx 0.02 --end 6 [--reuse] [--set KEY=VALUE ...] fish_pair fish_four_aligned fish_four_staggered

(--reuse takes a run whose summary.json is already in its directory. The
chart needs matplotlib: pip install -r docs/requirements.txt.)

`--free-pair` instead runs a tandem of two identical fish free in surge
(the leader's gait is the first fish of fish_four_staggered) and the same
fish free alone, and writes `free_pair.csv` (speed of each, per period).
"""

import argparse
import csv
import math
import re
import sys
from pathlib import Path

from scene_runs import REPO, TISPH, run_scene


def split_bodies(text):
    """The scene file's text before the first [[bodies]] and each [[bodies]] table."""
    parts = re.split(r"(?m)^\[\[bodies\]\]\s*$", text)
    return parts[0], ["[[bodies]]" + p for p in parts[1:]]


def body_name(table):
    return re.search(r'(?m)^name\s*=\s*"([^"]+)"', table).group(1)


def rename_scene(head, scene):
    return re.sub(r'(?m)^scene\s*=\s*"[^"]*"', f'scene = "{scene}"', head, count=1)


def run(tisph, config, out, sets, reuse=False):
    """Runs one scene (or, with `reuse`, takes the summary already in `out`);
    returns its summary (a blow-up is a summary; no summary at all exits)."""
    s = run_scene(tisph, config, out, sets, reuse)
    if s is None:
        sys.exit(f"{config}: no summary.json")
    return s


def period_rows(out, body, first=2):
    """The rows of `swimming_periods.csv` of `body` from period `first` on."""
    with open(out / "swimming_periods.csv") as f:
        return [r for r in csv.DictReader(f) if r["body"] == body and int(r["period"]) >= first]


def standard_error(values):
    n = len(values)
    if n < 2:
        return float("nan")
    mean = sum(values) / n
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)


def ratio(a, b):
    """a / b, None when either is missing (a run that failed before three periods)."""
    return None if a is None or b is None or b == 0 else a / b


def fish_stats(summary, out, body):
    entry = next(b for b in summary["swimming"] if b["body"] == body)
    rows = period_rows(out, body)
    return {
        "periods": entry["periods"],
        "thrust": entry["thrust_mean"],
        "thrust_se": standard_error([float(r["thrust_mean"]) for r in rows]),
        "power": entry["power_mean"],
        "power_se": standard_error([float(r["power_mean"]) for r in rows]),
        "thrust_per_power": entry["thrust_per_power"],
        "tail": entry["tail_excursion"],
    }


def schooling(args, sets):
    rows = []
    for scene in args.scenes:
        text = (REPO / "configs" / f"{scene}.toml").read_text()
        head, tables = split_bodies(text)
        out = args.out / scene
        school = run(args.tisph, REPO / "configs" / f"{scene}.toml", out / "school", sets, args.reuse)
        for table in tables:
            name = body_name(table)
            solo_scene = f"{scene}_solo_{name}"
            solo_file = out / f"{solo_scene}.toml"
            solo_file.parent.mkdir(parents=True, exist_ok=True)
            solo_file.write_text(rename_scene(head, solo_scene) + table)
            solo = run(args.tisph, solo_file, out / f"solo_{name}", sets, args.reuse)
            a = fish_stats(school, out / "school", name)
            b = fish_stats(solo, out / f"solo_{name}", name)
            gait = {k: re.search(rf"(?m)^{k}\s*=\s*([^\s#]+)", table).group(1)
                    for k in ("amplitude", "period", "phase")}
            rows.append({
                "scene": scene, "body": name, **gait,
                "dx": school["dx"], "t_end": school["t_end"], "periods": a["periods"],
                "school_status": school["status"], "solo_status": solo["status"],
                "school_thrust": a["thrust"], "school_thrust_se": a["thrust_se"],
                "solo_thrust": b["thrust"], "solo_thrust_se": b["thrust_se"],
                "school_power": a["power"], "school_power_se": a["power_se"],
                "solo_power": b["power"], "solo_power_se": b["power_se"],
                "school_thrust_per_power": a["thrust_per_power"],
                "solo_thrust_per_power": b["thrust_per_power"],
                "thrust_ratio": ratio(a["thrust"], b["thrust"]),
                "power_ratio": ratio(a["power"], b["power"]),
                "thrust_per_power_ratio": ratio(a["thrust_per_power"], b["thrust_per_power"]),
                "school_cpu_seconds": school["cpu_seconds"], "solo_cpu_seconds": solo["cpu_seconds"],
            })
    path = args.out / "schooling.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")
    chart(rows, args.out / "schooling.png", args)


def chart(rows, path, args):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    fig, axes = plt.subplots(len(scenes), 3, figsize=(13, 3.2 * len(scenes)), squeeze=False)
    for i, scene in enumerate(scenes):
        fish = [r for r in rows if r["scene"] == scene]
        x = list(range(len(fish)))
        labels = [f"{r['body']}\nA={r['amplitude']} T={r['period']}" for r in fish]
        for j, (key, title) in enumerate([("thrust", "mean thrust ⟨T⟩"),
                                          ("power", "mean power ⟨P⟩"),
                                          ("thrust_per_power", "⟨T⟩/⟨P⟩")]):
            ax = axes[i][j]
            def values(side):
                return [r[f"{side}_{key}"] if r[f"{side}_{key}"] is not None else math.nan for r in fish]

            school, solo = values("school"), values("solo")
            err = ([r.get(f"school_{key}_se", 0) for r in fish], [r.get(f"solo_{key}_se", 0) for r in fish])
            ax.bar([v - 0.2 for v in x], school, 0.4, yerr=err[0], label="in the school", color="tab:blue")
            ax.bar([v + 0.2 for v in x], solo, 0.4, yerr=err[1], label="alone", color="tab:gray")
            ax.set_xticks(x, labels, fontsize=8)
            ax.set_title(f"{scene}: {title}", fontsize=10)
            ax.axhline(0, color="black", lw=0.5)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.suptitle(f"Each fish in its school and alone (dx = {rows[0]['dx']}, t = {rows[0]['t_end']:g}, "
                 f"whole periods after the first two; bars: ± standard error over the periods)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def free_pair(args, sets):
    """A tandem of two identical fish free in surge, and the same fish free alone."""
    text = (REPO / "configs" / "fish_four_staggered.toml").read_text()
    head, tables = split_bodies(text)
    leader = tables[0]
    head = re.sub(r"(?m)^size\s*=.*$", f"size = [{args.tank[0]}, {args.tank[1]}]", head, count=1)
    y = args.tank[1] / 2

    def fish(name, x):
        t = re.sub(r'(?m)^name\s*=.*$', f'name = "{name}"', leader, count=1)
        t = re.sub(r"(?m)^position\s*=.*$", f"position = [{x}, {y}]", t, count=1)
        return t.rstrip() + '\nfree = ["surge"]\n\n'

    out = args.out / "free_pair"
    out.mkdir(parents=True, exist_ok=True)
    x0 = args.leader_x
    pair = out / "free_pair.toml"
    pair.write_text(rename_scene(head, "free_pair") + fish("leader", x0) + fish("follower", x0 + 1 + args.gap))
    alone = out / "free_alone.toml"
    alone.write_text(rename_scene(head, "free_alone") + fish("alone", x0))
    results = {}
    for config, name in [(pair, "pair"), (alone, "alone")]:
        results[name] = run(args.tisph, config, out / name, sets, args.reuse)
    rows = []
    for name, body in [("pair", "leader"), ("pair", "follower"), ("alone", "alone")]:
        for r in period_rows(out / name, body, first=0):
            rows.append({"run": name, "body": body, "period": r["period"], "speed": r["speed"],
                         "thrust_mean": r["thrust_mean"], "power_mean": r["power_mean"]})
        entry = next(b for b in results[name]["swimming"] if b["body"] == body)
        print(f"{name} {body}: speed over the window {entry['speed_mean']}, η {entry['froude_efficiency']}, "
              f"St {entry['strouhal']}, COT {entry['cost_of_transport']}, power {entry['power_mean']}")
    path = out / "free_pair.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenes", nargs="*", default=["fish_pair", "fish_four_aligned", "fish_four_staggered"])
    p.add_argument("--tisph", type=Path, default=TISPH)
    p.add_argument("--out", type=Path, default=REPO / "out" / "schooling")
    p.add_argument("--dx", type=float, default=0.02)
    p.add_argument("--end", type=float, default=6.0)
    p.add_argument("--reuse", action="store_true", help="take a run whose summary.json is already in its directory")
    p.add_argument("--set", action="append", default=[], help="more overrides for every run")
    p.add_argument("--free-pair", action="store_true")
    p.add_argument("--tank", type=float, nargs=2, default=[12.0, 3.0])
    p.add_argument("--leader-x", type=float, default=6.5)
    p.add_argument("--gap", type=float, default=0.5, help="leader's tail to follower's head, in L")
    args = p.parse_args()
    sets = [f"resolution.dx={args.dx}", f"time.end={args.end}", "output.frames=0"]
    sets += args.set
    args.out.mkdir(parents=True, exist_ok=True)
    if args.free_pair:
        free_pair(args, sets)
    else:
        schooling(args, sets)


if __name__ == "__main__":
    main()
