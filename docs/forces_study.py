#!/usr/bin/env python3
"""The force study of the README (section "Forces on a body"): runs the
release `tisph` on the body scenes at three resolutions and with the
settings compared, then writes docs/forces_study.csv and prints the tables.

    cargo build --release && python3 docs/forces_study.py [--reuse] [--quick]
        [--tisph BIN] [CASE ...]

--reuse keeps a case whose summary.json is already in out/forces_study/;
--quick leaves out the finest resolution of each study (the runs that take
minutes); CASE names (the first column of the tables) run those cases only
and replace their rows of the CSV, keeping the others. Standard library
only.
"""
import argparse
import csv
import sys
from pathlib import Path

from scene_runs import REPO as ROOT, TISPH, run_scene

OUT = ROOT / "out" / "forces_study"

PASSES_0_A2 = ["pressure.body_passes=0", "solver.shifting_coefficient=2"]

# (label, scene, --set overrides, finest: left out by --quick)
SEQ = ["pressure.body_pass_solver=sequential"]
GMRES = ["pressure.body_pass_solver=gmres"]
# cylinder_start's density term is a relaxation time τ = 0.0314; these give
# the fixed α = 0.3 it had before (or leave α to the case).
NO_TAU = ["pressure.density_relaxation_time=0"]
ALPHA = NO_TAU + ["pressure.density_relaxation=0.3"]
# cylinder_start at D/20, its default before it moved to D/50.
D20 = ["resolution.dx=0.05"]
# The density term as a displacement of the positions (α = 1).
POSITION = ['pressure.density_correction="position"']
POSITION_A1 = POSITION + ["pressure.density_relaxation=1.0"]
# moving_cylinder_re1000 at R/25 without the body passes.
R25_P0 = ["resolution.dx=0.04", "pressure.body_passes=0"]
# moving_cylinder_re1000 with the α = 0.3 it had before its default became 0.15.
MOVING_A03 = ["pressure.density_relaxation=0.3"]
CASES = [
    ("osc_dx0.2", "cylinder_oscillating", ["resolution.dx=0.2"], False),
    ("osc_dx0.1", "cylinder_oscillating", [], False),
    ("osc_dx0.05", "cylinder_oscillating", ["resolution.dx=0.05"], True),
    ("osc_dx0.025", "cylinder_oscillating", ["resolution.dx=0.025"], True),
    ("osc_dx0.025_cfl0.125", "cylinder_oscillating", ["resolution.dx=0.025", "solver.cfl=0.125"], True),
    ("osc_dx0.1_p4", "cylinder_oscillating", ["pressure.body_passes=4"], False),
    ("osc_dx0.1_p8_cfl0.125", "cylinder_oscillating", ["solver.cfl=0.125"], False),
    ("osc_dx0.1_seq4", "cylinder_oscillating", SEQ + ["pressure.body_passes=4"], False),
    ("osc_dx0.1_seq4_cfl0.125", "cylinder_oscillating",
     SEQ + ["pressure.body_passes=4", "solver.cfl=0.125"], False),
    ("osc_dx0.1_seq4_cfl0.0625", "cylinder_oscillating",
     SEQ + ["pressure.body_passes=4", "solver.cfl=0.0625"], False),
    ("osc_dx0.1_p0_A2", "cylinder_oscillating", PASSES_0_A2, False),
    ("osc_dx0.1_p0", "cylinder_oscillating", ["pressure.body_passes=0"], False),
    ("osc_dx0.1_p0_cfl0.125", "cylinder_oscillating", ["pressure.body_passes=0", "solver.cfl=0.125"], False),
    ("osc_dx0.1_wcsph", "cylinder_oscillating", ["solver.scheme=wcsph"], False),
    ("osc_dx0.1_isph_sph", "cylinder_oscillating", ["solver.scheme=isph-sph"], True),
    ("tau_osc_dt0.0521_a0.3", "cylinder_oscillating", ["time.dt_max=0.05214"], False),
    ("tau_osc_dt0.0521_a0.15", "cylinder_oscillating",
     ["time.dt_max=0.05214", "pressure.density_relaxation=0.15"], False),
    ("tau_start_D10_time0.0314", "cylinder_start", ["resolution.dx=0.1"], False),
    ("tau_start_D20_time0.0314", "cylinder_start", D20, False),
    ("tau_start_D40_time0.0314", "cylinder_start", ["resolution.dx=0.025"], True),
    ("tau_start_D40_time0.0314_cfl0.125", "cylinder_start",
     ["resolution.dx=0.025", "solver.cfl=0.125"], True),
    ("tau_start_D45_time0.0314", "cylinder_start", ["resolution.dx=0.022222222222222223"], True),
    ("tau_start_D50_time0.0314", "cylinder_start", [], True),
    # More passes: does the D/40–D/50 bias come from the passes' iteration?
    ("tau_start_D40_seq8", "cylinder_start", ["resolution.dx=0.025", "pressure.body_passes=8"], True),
    ("tau_start_D50_gmres8", "cylinder_start", GMRES + ["pressure.body_passes=8"], True),
    ("start_D10", "cylinder_start", ALPHA + ["resolution.dx=0.1"], False),
    ("start_D20", "cylinder_start", D20 + ALPHA, False),
    ("start_D40", "cylinder_start", ALPHA + ["resolution.dx=0.025"], True),
    ("start_D20_gmres4", "cylinder_start", D20 + ALPHA + GMRES, False),
    ("start_D40_gmres4", "cylinder_start", ALPHA + GMRES + ["resolution.dx=0.025"], True),
    ("start_D20_gmres8", "cylinder_start", D20 + ALPHA + GMRES + ["pressure.body_passes=8"], False),
    ("start_D20_p0", "cylinder_start", D20 + ALPHA + ["pressure.body_passes=0"], False),
    ("start_D20_p0_dt0.005", "cylinder_start", D20 + ALPHA + ["pressure.body_passes=0", "time.dt_max=0.005"], False),
    ("start_D20_p0_dt0.0025", "cylinder_start", D20 + ALPHA + ["pressure.body_passes=0", "time.dt_max=0.0025"], True),
    ("start_D20_p0_dt0.0025_a0.15", "cylinder_start",
     D20 + NO_TAU + ["pressure.body_passes=0", "time.dt_max=0.0025", "pressure.density_relaxation=0.15"], True),
    ("start_D40_p0_cfl0.125", "cylinder_start",
     ALPHA + ["resolution.dx=0.025", "pressure.body_passes=0", "solver.cfl=0.125"], True),
    # The density term at a fixed α against a fixed τ = Δt/α as Δt falls.
    ("tau_start_D20_dt0.005_a0.3", "cylinder_start", D20 + ALPHA + ["time.dt_max=0.005"], True),
    ("tau_start_D20_dt0.005_a0.15", "cylinder_start",
     D20 + NO_TAU + ["time.dt_max=0.005", "pressure.density_relaxation=0.15"], True),
    ("tau_start_D20_dt0.005_a0.159", "cylinder_start",
     D20 + NO_TAU + ["time.dt_max=0.005", "pressure.density_relaxation=0.159"], True),
    ("tau_start_D20_dt0.005_a0.165", "cylinder_start",
     D20 + NO_TAU + ["time.dt_max=0.005", "pressure.density_relaxation=0.165"], True),
    ("tau_start_D20_dt0.0025_a0.3", "cylinder_start", D20 + ALPHA + ["time.dt_max=0.0025"], True),
    ("tau_start_D20_dt0.0025_a0.0795", "cylinder_start",
     D20 + NO_TAU + ["time.dt_max=0.0025", "pressure.density_relaxation=0.0795"], True),
    ("tau_start_D20_dt0.0025_a0.085", "cylinder_start",
     D20 + NO_TAU + ["time.dt_max=0.0025", "pressure.density_relaxation=0.085"], True),
    ("tau_start_D20_p0_dt0.0025_a0.0795", "cylinder_start",
     D20 + NO_TAU + ["pressure.body_passes=0", "time.dt_max=0.0025", "pressure.density_relaxation=0.0795"], True),
    ("tau_start_D40_a0.1536", "cylinder_start",
     NO_TAU + ["resolution.dx=0.025", "pressure.density_relaxation=0.1536"], True),
    ("tau_start_Re3000_D20", "cylinder_start", D20 + ["fluid.reynolds=3000"], False),
    ("tau_start_Re3000_D35", "cylinder_start",
     ["resolution.dx=0.02857142857142857", "fluid.reynolds=3000"], True),
    ("tau_start_Re3000_D50", "cylinder_start", ["fluid.reynolds=3000"], True),
    ("tau_start_Re3000_D70", "cylinder_start",
     ["resolution.dx=0.014285714285714285", "fluid.reynolds=3000"], True),
    # Re = 40, whose boundary layer (2 √(ν t) = 0.22 D at t_R = 1) every
    # spacing resolves: what is left of the error there is not the layer's.
    ("tau_start_Re40_D10", "cylinder_start", ["resolution.dx=0.1", "fluid.reynolds=40"], False),
    ("tau_start_Re40_D20", "cylinder_start", D20 + ["fluid.reynolds=40"], False),
    ("tau_start_Re40_D40", "cylinder_start", ["resolution.dx=0.025", "fluid.reynolds=40"], True),
    # The number of sequential passes at three Re: the mean C_D moves with
    # it where the layer is thin in spacings, not at Re = 40.
    ("passes_start_Re40_D10_p1", "cylinder_start", ["resolution.dx=0.1", "fluid.reynolds=40", "pressure.body_passes=1"], False),
    ("passes_start_Re40_D10_p2", "cylinder_start", ["resolution.dx=0.1", "fluid.reynolds=40", "pressure.body_passes=2"], False),
    ("passes_start_Re40_D10_p8", "cylinder_start", ["resolution.dx=0.1", "fluid.reynolds=40", "pressure.body_passes=8"], False),
    ("passes_start_Re40_D10_p32", "cylinder_start", ["resolution.dx=0.1", "fluid.reynolds=40", "pressure.body_passes=32"], False),
    ("passes_start_Re40_D20_p16", "cylinder_start", D20 + ["fluid.reynolds=40", "pressure.body_passes=16"], False),
    ("passes_start_D10_p16", "cylinder_start", ["resolution.dx=0.1", "pressure.body_passes=16"], False),
    ("passes_start_D20_p16", "cylinder_start", D20 + ["pressure.body_passes=16"], False),
    ("passes_start_Re3000_D20_p16", "cylinder_start", D20 + ["fluid.reynolds=3000", "pressure.body_passes=16"], False),
    ("passes_start_Re3000_D35_p8", "cylinder_start",
     ["resolution.dx=0.02857142857142857", "fluid.reynolds=3000", "pressure.body_passes=8"], True),
    ("passes_start_D50_p0", "cylinder_start", ["pressure.body_passes=0"], True),
    ("passes_start_Re3000_D50_p0", "cylinder_start", ["fluid.reynolds=3000", "pressure.body_passes=0"], True),
    ("start_Re3000_D20", "cylinder_start", D20 + ALPHA + ["fluid.reynolds=3000"], False),
    ("start_Re3000_D20_gmres4", "cylinder_start", D20 + ALPHA + GMRES + ["fluid.reynolds=3000"], False),
    ("moving_cylinder", "moving_cylinder_re1000", MOVING_A03, False),
    ("moving_cylinder_gmres4", "moving_cylinder_re1000", MOVING_A03 + GMRES, False),
    ("moving_cylinder_gmres8", "moving_cylinder_re1000", MOVING_A03 + GMRES + ["pressure.body_passes=8"], False),
    ("moving_cylinder_p0", "moving_cylinder_re1000", MOVING_A03 + ["pressure.body_passes=0"], False),
    # The density term's α: 0.15 (the default now) and 0.3 at five spacings, 0.1 at three,
    # 0.2 and 0.05 at dx = 0.1; the cases without an α in their name are α = 0.3.
    ("moving_cylinder_a0.15", "moving_cylinder_re1000", [], False),
    ("moving_cylinder_a0.1", "moving_cylinder_re1000", ["pressure.density_relaxation=0.1"], False),
    ("moving_cylinder_a0.2", "moving_cylinder_re1000", ["pressure.density_relaxation=0.2"], False),
    ("moving_cylinder_a0.05", "moving_cylinder_re1000", ["pressure.density_relaxation=0.05"], False),
    ("moving_cylinder_dx0.08", "moving_cylinder_re1000", MOVING_A03 + ["resolution.dx=0.08"], False),
    ("moving_cylinder_a0.15_dx0.08", "moving_cylinder_re1000", ["resolution.dx=0.08"], False),
    ("moving_cylinder_a0.1_dx0.08", "moving_cylinder_re1000",
     ["resolution.dx=0.08", "pressure.density_relaxation=0.1"], False),
    ("moving_cylinder_dx0.0625", "moving_cylinder_re1000", MOVING_A03 + ["resolution.dx=0.0625"], True),
    ("moving_cylinder_a0.15_dx0.0625", "moving_cylinder_re1000", ["resolution.dx=0.0625"], True),
    ("moving_cylinder_dx0.05", "moving_cylinder_re1000", MOVING_A03 + ["resolution.dx=0.05"], True),
    ("moving_cylinder_a0.15_dx0.05", "moving_cylinder_re1000", ["resolution.dx=0.05"], True),
    ("moving_cylinder_a0.1_dx0.05", "moving_cylinder_re1000",
     ["resolution.dx=0.05", "pressure.density_relaxation=0.1"], True),
    ("moving_cylinder_dx0.04", "moving_cylinder_re1000", MOVING_A03 + ["resolution.dx=0.04"], True),
    ("moving_cylinder_a0.15_dx0.04", "moving_cylinder_re1000", ["resolution.dx=0.04"], True),
    ("moving_cylinder_a0.15_dx0.025", "moving_cylinder_re1000", ["resolution.dx=0.025"], True),
    ("moving_cylinder_a0.15_dx0.02", "moving_cylinder_re1000", ["resolution.dx=0.02"], True),
    ("moving_cylinder_a0.15_dx0.025_cfl0.125", "moving_cylinder_re1000", ["resolution.dx=0.025", "solver.cfl=0.125"], True),
    ("moving_cylinder_a0.15_A1", "moving_cylinder_re1000", ["solver.shifting_coefficient=1"], False),
    ("moving_cylinder_a0.15_A3", "moving_cylinder_re1000", ["solver.shifting_coefficient=3"], False),
    # The number of sequential passes: the mean C_D falls as they grow.
    ("moving_cylinder_a0.15_p1", "moving_cylinder_re1000", ["pressure.body_passes=1"], False),
    ("moving_cylinder_a0.15_p2", "moving_cylinder_re1000", ["pressure.body_passes=2"], False),
    ("moving_cylinder_a0.15_p6", "moving_cylinder_re1000", ["pressure.body_passes=6"], False),
    ("moving_cylinder_a0.15_p8", "moving_cylinder_re1000", ["pressure.body_passes=8"], False),
    ("moving_cylinder_a0.15_p16", "moving_cylinder_re1000", ["pressure.body_passes=16"], False),
    ("moving_cylinder_a0.15_p32", "moving_cylinder_re1000", ["pressure.body_passes=32"], False),
    ("moving_cylinder_a0.15_dx0.04_p16", "moving_cylinder_re1000",
     ["resolution.dx=0.04", "pressure.body_passes=16"], True),
    # Fewer passes where the layer is resolved: the scatter falls.
    ("moving_cylinder_a0.15_p0", "moving_cylinder_re1000", ["pressure.body_passes=0"], False),
    ("moving_cylinder_a0.15_dx0.05_p0", "moving_cylinder_re1000",
     ["resolution.dx=0.05", "pressure.body_passes=0"], True),
    ("moving_cylinder_a0.15_dx0.04_p0", "moving_cylinder_re1000",
     R25_P0, True),
    ("moving_cylinder_a0.15_dx0.04_p1", "moving_cylinder_re1000",
     ["resolution.dx=0.04", "pressure.body_passes=1"], True),
    ("moving_cylinder_a0.15_dx0.04_p2", "moving_cylinder_re1000",
     ["resolution.dx=0.04", "pressure.body_passes=2"], True),
    ("moving_cylinder_a0.15_dx0.025_p0", "moving_cylinder_re1000",
     ["resolution.dx=0.025", "pressure.body_passes=0"], True),
    ("moving_cylinder_a0.15_dx0.02_p0", "moving_cylinder_re1000",
     ["resolution.dx=0.02", "pressure.body_passes=0"], True),
    ("moving_cylinder_a0.15_dx0.0125_p0", "moving_cylinder_re1000",
     ["resolution.dx=0.0125", "pressure.body_passes=0"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_cfl0.125", "moving_cylinder_re1000",
     R25_P0 + ["solver.cfl=0.125"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_A1", "moving_cylinder_re1000",
     R25_P0 + ["solver.shifting_coefficient=1"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_A3", "moving_cylinder_re1000",
     R25_P0 + ["solver.shifting_coefficient=3"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_wendland", "moving_cylinder_re1000",
     R25_P0 + ['solver.kernel="wendland-c2"'], True),
    ("moving_cylinder_a0.15_dx0.04_p0_h1.5", "moving_cylinder_re1000",
     R25_P0 + ["solver.h_over_dx=1.5"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_mls4", "moving_cylinder_re1000",
     R25_P0 + ["pressure.mls_radius_over_dx=4"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_mls5", "moving_cylinder_re1000",
     R25_P0 + ["pressure.mls_radius_over_dx=5"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_element1", "moving_cylinder_re1000",
     R25_P0 + ["pressure.element_size_over_dx=1"], True),
    ("moving_cylinder_a0.15_dx0.04_p0_element3", "moving_cylinder_re1000",
     R25_P0 + ["pressure.element_size_over_dx=3"], True),
    ("moving_cylinder_a0.15_dx0.02_p0_mls4", "moving_cylinder_re1000",
     ["resolution.dx=0.02", "pressure.body_passes=0", "pressure.mls_radius_over_dx=4"], True),
    ("moving_cylinder_a0.15_dx0.0125_p0_mls4", "moving_cylinder_re1000",
     ["resolution.dx=0.0125", "pressure.body_passes=0", "pressure.mls_radius_over_dx=4"], True),
    ("moving_cylinder_a0.075_dx0.04_p0", "moving_cylinder_re1000",
     R25_P0 + ["pressure.density_relaxation=0.075"], True),
    ("moving_cylinder_a0_dx0.04_p0", "moving_cylinder_re1000",
     R25_P0 + ["pressure.density_relaxation=0"], True),
    # Smoother operators do not lower the scatter.
    ("moving_cylinder_a0.15_h1.5", "moving_cylinder_re1000", ["solver.h_over_dx=1.5"], False),
    ("moving_cylinder_a0.15_mls4", "moving_cylinder_re1000", ["pressure.mls_radius_over_dx=4"], False),
    ("moving_cylinder_a0.15_element1", "moving_cylinder_re1000", ["pressure.element_size_over_dx=1"], False),
    # Without the density term: the sequential passes blow up at step 20, GMRES's do not.
    ("moving_cylinder_a0", "moving_cylinder_re1000", ["pressure.density_relaxation=0"], False),
    ("moving_cylinder_a0_gmres4", "moving_cylinder_re1000",
     ["pressure.density_relaxation=0"] + GMRES, False),
    ("moving_cylinder_a0_p0", "moving_cylinder_re1000",
     ["pressure.density_relaxation=0", "pressure.body_passes=0"], False),
    ("moving_cylinder_a0.15_gmres4", "moving_cylinder_re1000", GMRES, False),
    ("moving_cylinder_cfl0.125", "moving_cylinder_re1000", MOVING_A03 + ["solver.cfl=0.125"], False),
    ("moving_cylinder_cfl0.0625", "moving_cylinder_re1000", MOVING_A03 + ["solver.cfl=0.0625"], False),
    ("moving_cylinder_cfl0.0625_a0.075", "moving_cylinder_re1000",
     ["solver.cfl=0.0625", "pressure.density_relaxation=0.075"], False),
    ("tau_moving_cfl0.125_a0.15", "moving_cylinder_re1000",
     ["solver.cfl=0.125", "pressure.density_relaxation=0.15"], False),
    ("tau_moving_time0.635", "moving_cylinder_re1000",
     ["pressure.density_relaxation=0", "pressure.density_relaxation_time=0.635"], False),
    ("tau_moving_time0.2", "moving_cylinder_re1000",
     ["pressure.density_relaxation=0", "pressure.density_relaxation_time=0.2"], False),
    ("tau_moving_time0.063", "moving_cylinder_re1000",
     ["pressure.density_relaxation=0", "pressure.density_relaxation_time=0.063"], False),
    # The block keeps α = 0.3: 0.15 and 0.1 blow it up.
    ("moving_block", "moving_block_re1000", [], False),
    ("moving_block_a0.15", "moving_block_re1000", ["pressure.density_relaxation=0.15"], False),
    ("moving_block_a0.1", "moving_block_re1000", ["pressure.density_relaxation=0.1"], False),
    ("fish_wcsph", "fish_single", ["solver.scheme=wcsph", "solver.shifting_coefficient=2"], False),
    ("fish_fem_p0", "fish_single", ["pressure.body_passes=0"], False),
    ("fish_fem_seq4", "fish_single", SEQ + ["pressure.body_passes=4"], False),
    ("fish_fem_p4", "fish_single", ["pressure.body_passes=4"], False),
    ("fish_fem_p8", "fish_single", [], False),
    ("fish_fem_a0.15", "fish_single", ["pressure.density_relaxation=0.15"], False),
    # The density term in the positions (pressure.density_correction).
    ("position_moving_a1_p0", "moving_cylinder_re1000", POSITION_A1 + ["pressure.body_passes=0"], False),
    ("position_moving_a1_dx0.04_p0", "moving_cylinder_re1000", POSITION_A1 + R25_P0, True),
    ("position_moving_a0.6_dx0.04_p0", "moving_cylinder_re1000",
     POSITION + ["pressure.density_relaxation=0.6"] + R25_P0, True),
    ("position_moving_a1_dx0.02_p0", "moving_cylinder_re1000",
     POSITION_A1 + ["resolution.dx=0.02", "pressure.body_passes=0"], True),
    ("position_moving_a1_dx0.0125_p0", "moving_cylinder_re1000",
     POSITION_A1 + ["resolution.dx=0.0125", "pressure.body_passes=0"], True),
    ("position_osc_a1_p0", "cylinder_oscillating", POSITION_A1 + ["pressure.body_passes=0"], False),
    ("position_osc_a1", "cylinder_oscillating", POSITION_A1, False),
    ("position_start_D20_a1", "cylinder_start", POSITION_A1 + NO_TAU + D20, True),
    ("position_start_D20_a1_p0", "cylinder_start", POSITION_A1 + NO_TAU + D20 + ["pressure.body_passes=0"], True),
]


def force_noise(out, t_from):
    """RMS of fx and fy about their running mean over 0.1 time units, over the
    standard deviation of that running mean, for t >= t_from (the fish)."""
    rows = [r for r in csv.DictReader(open(out / "forces.csv")) if float(r["t"]) >= t_from]
    t = [float(r["t"]) for r in rows]
    result = []
    for column in ("fx", "fy"):
        v = [float(r[column]) for r in rows]
        smooth = []
        for ti in t:
            near = [v[j] for j in range(len(v)) if abs(t[j] - ti) <= 0.05]
            smooth.append(sum(near) / len(near))
        mean = sum(smooth) / len(smooth)
        signal = (sum((s - mean) ** 2 for s in smooth) / len(smooth)) ** 0.5
        noise = (sum((x - s) ** 2 for x, s in zip(v, smooth)) / len(v)) ** 0.5
        result += [noise, signal]
    return result


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cases", nargs="*", help="run these cases only (default: every case)")
    p.add_argument("--reuse", action="store_true", help="keep a case whose summary.json is already in out/forces_study/")
    p.add_argument("--quick", action="store_true", help="leave out the finest resolution of each study")
    p.add_argument("--tisph", type=Path, default=TISPH, help="the tisph binary (default: the release build)")
    args = p.parse_args()
    known = [label for label, *_ in CASES]
    unknown = [c for c in args.cases if c not in known]
    if unknown:
        p.error(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(known)}")
    rows = []
    for label, scene, sets, finest in CASES:
        if (args.quick and finest) or (args.cases and label not in args.cases):
            continue
        s = run_scene(args.tisph, scene, OUT / label, sets, args.reuse)
        if s is None:
            rows.append({"case": label, "scene": scene, "status": "no summary"})
            continue
        row = {
            "case": label,
            "scene": scene,
            "sets": " ".join(sets),
            "status": s["status"][:60],
            "dx": s["dx"],
            "particles": s["particles"]["fluid"],
            "steps": s["steps"],
            "cpu_s": round(s["cpu_seconds"], 1),
        }
        passes = s.get("body_passes") or {}
        row["pass_residual_median"] = passes.get("median")
        for o in s.get("oscillation", []):
            for key in ("ca", "ca_relative_error", "r_squared", "residual_rms",
                        "model_amplitude", "max_step_jump", "damping"):
                row[key] = o.get(key)
        for d in s.get("drag", []):
            for key in ("cd_mean_t_r_1_5", "scatter_about_running_mean",
                        "mean_relative_error_t_r_1_5", "start_impulse_step_1",
                        "start_impulse_steps_1_5"):
                row[key] = d.get(key)
        if scene.startswith("fish") and s["status"] == "ok":
            fx_noise, fx_signal, fy_noise, fy_signal = force_noise(OUT / label, 1.0)
            row.update(fx_noise=fx_noise, fx_signal=fx_signal,
                       fy_noise=fy_noise, fy_signal=fy_signal)
        rows.append(row)
    target = ROOT / "docs" / "forces_study.csv"
    written = rows
    if args.cases and target.exists():
        # The named cases replace their rows; the others keep theirs (in
        # the study's order, then any the study no longer lists).
        mine = {r["case"]: r for r in rows}
        with open(target, newline="") as f:
            kept = {r["case"]: r for r in csv.DictReader(f)}
        merged = {**kept, **mine}
        written = [merged.pop(label) for label in known if label in merged] + list(merged.values())
    keys = []
    for row in written:
        keys += [k for k in row if k not in keys]
    with open(target, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for row in written:
            writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in row.items()})
    print(f"wrote {target}", file=sys.stderr)
    print_tables(rows)


def percent(row, key, spec):
    """A fraction of the row as a percentage, or – when the run has none
    (a blow-up before the window)."""
    value = row.get(key)
    return "–" if value is None else f"{100 * value:{spec}} %"


def cell(row, key, digits=3):
    value = row.get(key)
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def print_tables(rows):
    """The README's three tables, in Markdown."""
    by = {r["case"]: r for r in rows if "dx" in r}
    print("\n| case | scheme, settings | dx | particles | steps | CPU s | C_a | vs 1.148 | R² | residual RMS | force amplitude | largest jump | passes leave |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, r in by.items():
        if r["scene"] != "cylinder_oscillating":
            continue
        print(f"| {label} | {r['sets'] or 'defaults'} | {r['dx']} | {r['particles']} | {r['steps']} | "
              f"{r['cpu_s']} | {cell(r, 'ca')} | {percent(r, 'ca_relative_error', '+.1f')} | "
              f"{cell(r, 'r_squared')} | {cell(r, 'residual_rms')} | {cell(r, 'model_amplitude')} | "
              f"{cell(r, 'max_step_jump')} | {cell(r, 'pass_residual_median')} |")
    print("\n| case | settings | dx | particles | steps | CPU s | mean C_D, t_R 1–5 | mean rel. error vs K&L | scatter | start impulse, step 1 / steps 1–5 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, r in by.items():
        if r["scene"] != "cylinder_start":
            continue
        print(f"| {label} | {r['sets'] or 'defaults'} | {r['dx']} | {r['particles']} | {r['steps']} | "
              f"{r['cpu_s']} | {cell(r, 'cd_mean_t_r_1_5')} | "
              f"{percent(r, 'mean_relative_error_t_r_1_5', '.1f')} | {cell(r, 'scatter_about_running_mean')} | "
              f"{cell(r, 'start_impulse_step_1', 2)} / {cell(r, 'start_impulse_steps_1_5', 2)} |")
    print("\n| case | settings | dx | steps | CPU s | status | force noise |")
    print("|---|---|---|---|---|---|---|")
    for label, r in by.items():
        if r["scene"] in ("moving_cylinder_re1000", "moving_block_re1000"):
            noise = (f"C_D mean {cell(r, 'cd_mean_t_r_1_5')}, scatter about the running mean "
                     f"{cell(r, 'scatter_about_running_mean')}")
        elif r["scene"] == "fish_single" and "fx_noise" in r:
            noise = (f"fx {r['fx_noise']:.3f} on a signal of {r['fx_signal']:.3f}, "
                     f"fy {r['fy_noise']:.3f} on {r['fy_signal']:.3f}")
        elif r["scene"] == "fish_single":
            noise = "–"
        else:
            continue
        print(f"| {label} | {r['sets'] or 'defaults'} | {r['dx']} | {r['steps']} | {r['cpu_s']} | "
              f"{r['status']} | {noise} |")


if __name__ == "__main__":
    main()
