"""One run of a scene for the scripts of docs/: `tisph run SCENE --standalone
--quiet --out OUT --set ...`, or, when asked, the run already in OUT.
Standard library only.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TISPH = REPO / "target" / "release" / "tisph"


def run_scene(tisph, scene, out, sets=(), reuse=False, threads=None):
    """Runs `scene` (a name or a file) into `out` with the `--set` overrides
    `sets` (on `threads` threads when given) and returns its summary.json,
    or None when the run left none (the tail of its stderr is printed).

    With `reuse`, a summary already in `out` stands for the run, unless that
    run was stopped by a signal (a killed run is run again). Otherwise an
    earlier summary is removed first, so that a run that fails to write one
    is not mistaken for it. Progress goes to stderr."""
    out = Path(out)
    summary = out / "summary.json"
    if reuse and summary.exists():
        s = json.loads(summary.read_text())
        if not s["status"].startswith("stopped by a signal"):
            print(f"{out}: reused, {s['status']}, {s['steps']} steps", file=sys.stderr, flush=True)
            return s
    summary.unlink(missing_ok=True)
    command = [str(tisph), "run", str(scene), "--standalone", "--quiet", "--out", str(out)]
    for s in sets:
        command += ["--set", s]
    print(" ".join(command[1:]), file=sys.stderr, flush=True)
    env = dict(os.environ)
    if threads:
        env["RAYON_NUM_THREADS"] = str(threads)
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=env)
    except FileNotFoundError:
        sys.exit(f"no tisph binary at {tisph} (build it: cargo build --release)")
    if not summary.exists():
        print(f"{scene} into {out}: exit {done.returncode}, no summary.json: "
              f"{done.stderr.strip()[-400:]}", file=sys.stderr, flush=True)
        return None
    s = json.loads(summary.read_text())
    print(f"  {s['status']}, {s['steps']} steps, {s['cpu_seconds']:.1f} CPU s",
          file=sys.stderr, flush=True)
    return s
