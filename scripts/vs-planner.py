#!/usr/bin/env python3
"""Each run of the given sweeps against the planner on the same evaluation episodes.

    python3 scripts/vs-planner.py results/obstacles/SWEEP [...]

For every run folder `SWEEP/runs/*/eval.json` (written by `trainer eval`, whose
`baseline` on a map is the planner): the policy's and the planner's mean steps, the
policy's all-in share, the mean per-episode difference in steps (policy - planner) with
its standard error, and the episodes the policy finished sooner; then the same over every
run of the sweep. A missing or malformed file is an error naming it.
"""
import json
import statistics
import sys
from pathlib import Path


def differences(path: Path) -> tuple[dict, list[float]]:
    try:
        report = json.loads(path.read_text())
        policy, planner = report["policy"], report["baseline"]
        diff = [float(p) - float(b) for p, b in zip(policy["steps"], planner["steps"], strict=True)]
    except (OSError, ValueError, KeyError, TypeError) as e:
        sys.exit(f"vs-planner: {path} is not an evaluation report: {e}")
    if len(diff) < 2:
        sys.exit(f"vs-planner: {path} holds fewer than 2 episodes")
    return report, diff


def line(name: str, diff: list[float]) -> str:
    se = statistics.stdev(diff) / len(diff) ** 0.5
    faster = sum(d < 0 for d in diff)
    return f"{name}: {statistics.mean(diff):+.1f} steps per episode (standard error {se:.1f}), {faster} of {len(diff)} episodes faster"


def main(sweeps: list[str]) -> None:
    if not sweeps:
        sys.exit(__doc__)
    for sweep in map(Path, sweeps):
        runs = sorted(sweep.glob("runs/*/eval.json"))
        if not runs:
            sys.exit(f"vs-planner: no runs/*/eval.json under {sweep}")
        pooled: list[float] = []
        for path in runs:
            report, diff = differences(path)
            pooled += diff
            p, b = report["policy"], report["baseline"]
            print(f"{path.parent.name}: policy {p['mean_steps']:.1f} steps, "
                  f"{100 * p['success_rate']:.0f}% all-in; planner {b['mean_steps']:.1f}; "
                  + line("policy - planner", diff))
        print(line(f"{sweep.name}, all runs", pooled))


if __name__ == "__main__":
    main(sys.argv[1:])
