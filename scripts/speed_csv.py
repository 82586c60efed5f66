"""What the speed table's per-seed scripts share (scripts/straight-in0.sh,
scripts/best-seeds.sh): the planner's mean steps per cell, a run set against another
on the same episodes, and the CSV written whole or not at all."""
import csv
import io
import json
import math
import os


def planner_steps(path="results/speed/speed.csv"):
    """The planner's mean steps per (preset, swimmers) of the speed table."""
    return {
        (r["preset"], r["swimmers"]): float(r["steps"])
        for r in csv.DictReader(open(path))
        if r["method"] == "planner"
    }


def against(steps, ref_dir):
    """The mean per-episode step difference of `steps` against the run in `ref_dir`
    (its eval.json, the same episodes) and its standard error, as printed figures."""
    ref = json.load(open(os.path.join(ref_dir, "eval.json")))["policy"]["steps"]
    d = [x - y for x, y in zip(steps, ref)]
    m = sum(d) / len(d)
    sd = math.sqrt(sum((x - m) ** 2 for x in d) / len(d))
    return f"{m:.1f}", f"{sd / math.sqrt(len(d)):.1f}"


def write_rows(rows, out):
    """Writes `rows` (dicts, one header) to `out` through a temporary file, and prints them."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    with open(out + ".tmp", "w") as f:
        f.write(buf.getvalue())
    os.replace(out + ".tmp", out)
    print(buf.getvalue(), end="")
