#!/usr/bin/env python3
"""Writes SWEEP/runs.csv for a folder of distilled map runs (scripts/distill-obstacles.sh).

Each SWEEP/runs/<preset>-n<N>-rpo-s<seed>/ holds a `trainer distill` run (distill.json),
perhaps fine-tuned since by `trainer train --resume` (metrics.csv then has its
iterations), and its evaluation (eval.json: the policy, the planning baseline and the plain
rule on the same 100 episodes). The rows have the columns of the `trainer table` sweeps'
runs.csv, so that scripts/obstacles-table.py combines them. For a distilled run `steps` is
the environment steps of the distillation's labelled episodes (every round's),
`train_seconds` its wall time, and `return_last100` is empty (no RL); for a fine-tuned one
`steps` and `return_last100` are the RL run's (its last metrics row) and `train_seconds`
is empty (a resumed run records no wall time). `paper` is empty. SWEEP/settings.json
(written by the script) says how they were made.

    python3 scripts/distilled-runs.py results/obstacles/posts-distill
"""
import csv
import json
import re
import sys
from pathlib import Path

COLUMNS = [
    "preset", "swimmers", "algo", "seed", "paper", "return_last100", "eval_absorbed",
    "eval_success", "baseline_absorbed", "baseline_success", "eval_steps", "baseline_steps",
    "steps", "train_seconds",
]
NAME = re.compile(r"^(env-4-[a-z]+)-n(\d+)-(ppo|rpo)-s(\d+)$")


def main(sweep: Path) -> None:
    rows = []
    for run in sorted((sweep / "runs").iterdir() if (sweep / "runs").is_dir() else []):
        m = NAME.match(run.name)
        if not m or not (run / "distill.json").exists():
            continue
        if not (run / "eval.json").exists():
            sys.exit(f"{run}: distilled but not evaluated (trainer eval --run {run})")
        d = json.loads((run / "distill.json").read_text())
        e = json.loads((run / "eval.json").read_text())
        p, b = e["policy"], e["baseline"]
        with (run / "metrics.csv").open(newline="") as f:
            iterations = list(csv.DictReader(f))
        if iterations:
            last = iterations[-1]
            steps, ret, seconds = last["global_step"], last["return_last100"], ""
        else:
            steps, ret = sum(r["labels"] for r in d["rounds"]), ""
            seconds = round(d["seconds"], 1)
        rows.append({
            "preset": m[1], "swimmers": m[2], "algo": m[3], "seed": m[4],
            "paper": "", "return_last100": ret,
            "eval_absorbed": p["mean_absorbed"], "eval_success": p["success_rate"],
            "baseline_absorbed": b["mean_absorbed"], "baseline_success": b["success_rate"],
            "eval_steps": p["mean_steps"], "baseline_steps": b["mean_steps"],
            "steps": steps, "train_seconds": seconds,
        })
    if not rows:
        sys.exit(f"{sweep}/runs: no distilled run")
    rows.sort(key=lambda r: (r["preset"], int(r["swimmers"]), int(r["seed"])))
    tmp = sweep / "runs.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    tmp.replace(sweep / "runs.csv")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: distilled-runs.py SWEEP_DIR")
    main(Path(sys.argv[1]))
