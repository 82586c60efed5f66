"""What the speed table's per-seed scripts share (scripts/straight-in0.sh,
scripts/best-seeds.sh, scripts/rollout-iterations.sh): the planner's mean steps per cell,
a run set against another on the same episodes, and the CSV written whole or not at all.
Run as a script, it sets runs against references (`main`)."""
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


def mean_se(d):
    """The mean of the differences `d` and its standard error."""
    m = sum(d) / len(d)
    sd = math.sqrt(sum((x - m) ** 2 for x in d) / len(d))
    return m, sd / math.sqrt(len(d))


def against(steps, ref_dir):
    """The mean per-episode step difference of `steps` against the run in `ref_dir`
    (its eval.json, the same episodes) and its standard error, as printed figures."""
    m, se = mean_se([x - y for x, y in zip(steps, episode_steps(ref_dir))])
    return f"{m:.1f}", f"{se:.1f}"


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


def merge_rows(path, rows, key):
    """`rows` merged into the CSV at `path` (if it exists) by the columns `key`: a key's
    old rows give way to its new ones, at the place of its first old row; keys only in
    `rows` follow, in their order. Rows must have the CSV's columns."""
    if not os.path.isfile(path):
        return rows
    old = list(csv.DictReader(open(path)))
    if old and rows and list(old[0]) != list(rows[0]):
        raise SystemExit(f"speed_csv: {path} has columns {list(old[0])}, new rows {list(rows[0])}")
    k = lambda r: tuple(r[c] for c in key)
    new = {}
    for r in rows:
        new.setdefault(k(r), []).append(r)
    merged, placed = [], set()
    for r in old:
        if k(r) not in new:
            merged.append(r)
        elif k(r) not in placed:
            merged += new[k(r)]
            placed.add(k(r))
    return merged + [r for cell, rs in new.items() if cell not in placed for r in rs]


def episode_steps(run_dir):
    """The policy's steps per evaluation episode of the run in `run_dir` (its eval.json)."""
    path = os.path.join(run_dir, "eval.json")
    if not os.path.isfile(path):
        raise SystemExit(f"speed_csv: {path} is missing (trainer eval --run {run_dir} --seed 1)")
    return json.load(open(path))["policy"]["steps"]


def main(args):
    """`python3 scripts/speed_csv.py RUN REF [RUN REF ...]`: each RUN set, episode by
    episode, against its REF (runs evaluated on the same episodes), then all pairs pooled."""
    if not args or len(args) % 2:
        raise SystemExit("usage: python3 scripts/speed_csv.py RUN REF [RUN REF ...]")
    pooled = []
    for run, ref in zip(args[::2], args[1::2]):
        steps, ref_steps = episode_steps(run), episode_steps(ref)
        if len(steps) != len(ref_steps):
            raise SystemExit(f"speed_csv: {run} has {len(steps)} episodes, {ref} {len(ref_steps)}")
        d = [x - y for x, y in zip(steps, ref_steps)]
        m, se = mean_se(d)
        print(f"{run}: {sum(steps) / len(steps):.1f} steps against {ref}'s "
              f"{sum(ref_steps) / len(ref_steps):.1f}: {m:.1f} per episode (standard error {se:.1f})")
        pooled += d
    if len(args) > 2:
        m, se = mean_se(pooled)
        print(f"all pairs: {m:.1f} steps per episode (standard error {se:.1f}) "
              f"over {len(pooled)} episodes")

if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
