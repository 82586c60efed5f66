#!/usr/bin/env python3
"""A run's evaluation, split by the episodes its policy finishes (README, "Obstacles and
vessels", the maze by RL): how many it finishes, its mean steps on them and the
planner's (the run's baseline) on the same episodes, and how many swimmers it delivers
in the others. Reads each run's eval.json (`trainer table` or `trainer eval` writes it).

    python3 scripts/finished-episodes.py RUN_DIR [RUN_DIR...]
"""
import json
import sys
from collections import Counter
from pathlib import Path


def main(dirs):
    if not dirs:
        sys.exit(__doc__)
    print("run,finished,policy_steps_finished,planner_steps_same,absorbed_in_the_others")
    for d in dirs:
        path = Path(d) / "eval.json"
        try:
            e = json.loads(path.read_text())
            policy, planner = e["policy"], e["baseline"]
            n = e["swimmers"]
            absorbed, steps, pl_steps = policy["absorbed"], policy["steps"], planner["steps"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            sys.exit(f"{path}: not a run's evaluation ({err})")
        done = [i for i, a in enumerate(absorbed) if a == n]
        mean = lambda xs: f"{sum(xs) / len(xs):.1f}" if xs else ""
        others = Counter(a for a in absorbed if a != n)
        rest = " ".join(f"{a}x{c}" for a, c in sorted(others.items()))
        print(f"{d},{len(done)}/{len(absorbed)},{mean([steps[i] for i in done])},"
              f"{mean([pl_steps[i] for i in done])},{rest}")


if __name__ == "__main__":
    main(sys.argv[1:])
