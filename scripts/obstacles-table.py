#!/usr/bin/env python3
"""Combines the env-4-* sweeps under results/obstacles/ (scripts/reproduce-obstacles.sh).

Reads every SWEEP/runs.csv (one `trainer table` output folder per map and setting) and
each run's eval.json (the policy, the planning baseline and the plain nearest-free rule
on the same 100 evaluation episodes), and writes
  runs.csv  every run: the columns of results/runs.csv (baseline = the planner), then
            sweep, plain_absorbed, plain_success, plain_steps, curriculum;
  table.md  one row per map, swarm size, training length and map curriculum: means over
            the seeds.
The run folders (SWEEP/runs/) are not committed: a run whose eval.json is gone keeps the
plain rule's figures of the committed runs.csv (the record), and is an error if that has
none either. The map curriculum (`--map-curriculum KIND`) is read from the sweep's
settings.json; the bare flag (its first spelling, before `reverse` existed) is `target`.
A sweep of distilled runs (scripts/distill-obstacles.sh: settings.json has
"distill_rounds", and "rl_steps" when they were fine-tuned) is its own row, "distilled" in
the training column; the others' training is their RL steps (and the encoding, when the
sweep chose one: "RL, ENCODING" in runs.csv's training column, then a step cost or a
shaping the sweep set). Sweeps of the same map, swarm size, training and curriculum
share a row (more seeds of a cell in a sweep of their own); a seed in two of them is an
error.

    python3 scripts/obstacles-table.py results/obstacles
"""
import csv
import json
import re
import sys
from pathlib import Path


def curriculum(sweep_dir: Path) -> str:
    extra = json.loads((sweep_dir / "settings.json").read_text()).get("extra", [])
    if "--map-curriculum" not in extra:
        return "-"
    i = extra.index("--map-curriculum")
    kind = extra[i + 1] if i + 1 < len(extra) else ""
    return kind if kind in ("target", "reverse") else "target"


def training(sweep_dir: Path) -> str:
    settings = json.loads((sweep_dir / "settings.json").read_text())
    rounds = settings.get("distill_rounds")
    if rounds is None:
        # An RL sweep: "-", or "RL, ENCODING" when it chose an encoding, then the reward's
        # changes ("step cost C", "shaping C" with its metric when not straight).
        extra = settings.get("extra", [])

        def value(flag: str):
            i = extra.index(flag) if flag in extra else -1
            return extra[i + 1] if 0 <= i < len(extra) - 1 else None

        parts = [f"RL, {value('--encoding')}"] if value("--encoding") else ["RL"]
        if value("--rpo-alpha"):
            parts.append(f"RPO alpha {value('--rpo-alpha')}")
        if value("--gamma"):
            parts.append(f"gamma {value('--gamma')}")
        if value("--step-cost"):
            parts.append(f"step cost {value('--step-cost')}")
        if value("--shaping"):
            metric = value("--shaping-metric")
            parts.append(f"shaping {value('--shaping')}" + (f" ({metric})" if metric else ""))
        return ", ".join(parts) if len(parts) > 1 or value("--encoding") else "-"
    tuned = settings.get("rl_steps")
    then = f", then {tuned / 1e6:.1f}M RL" if tuned else ""
    encoding = f", {settings['encoding']}" if settings.get("encoding") else ""
    options = settings.get("options", [])

    def option(flag):
        return options[options.index(flag) + 1] if flag in options[:-1] else None

    noise = option("--steer-noise")
    noisy = f", steering noise {noise} rad" if noise else ""
    # The search among the walls as teacher (`--map-teacher search`), with its horizon.
    teacher = ""
    if option("--map-teacher") == "search":
        teacher = f", taught by the search (horizon {option('--horizon') or 500})"
    return f"distilled, {rounds} rounds{encoding}{noisy}{teacher}{then}"


def main(out: Path) -> None:
    rows = []
    header = None
    record = {}
    if (out / "runs.csv").exists():
        with (out / "runs.csv").open(newline="") as f:
            for r in csv.DictReader(f):
                key = (r["sweep"], r["preset"], r["swimmers"], r["algo"], r["seed"])
                record[key] = r
    for runs in sorted(out.glob("*/runs.csv")):
        if runs.parent == out:
            continue
        sweep = runs.parent.name
        kind = curriculum(runs.parent)
        how = training(runs.parent)
        with runs.open(newline="") as f:
            reader = csv.DictReader(f)
            if header is None:
                header = list(reader.fieldnames)
            elif list(reader.fieldnames) != header:
                sys.exit(f"{runs}: columns differ from the other sweeps'")
            for r in reader:
                name = f"{r['preset']}-n{r['swimmers']}-{r['algo']}-s{r['seed']}"
                ev_path = runs.parent / "runs" / name / "eval.json"
                r["sweep"] = sweep
                if ev_path.exists():
                    plain = json.loads(ev_path.read_text()).get("plain_baseline")
                    if plain is None:
                        sys.exit(f"{name}: eval.json has no plain_baseline (not a map run?)")
                    r["plain_absorbed"] = plain["mean_absorbed"]
                    r["plain_success"] = plain["success_rate"]
                    r["plain_steps"] = plain["mean_steps"]
                else:
                    old = record.get((sweep, r["preset"], r["swimmers"], r["algo"], r["seed"]))
                    if old is None:
                        sys.exit(f"{sweep}/{name}: no eval.json and no row in {out}/runs.csv")
                    for k in ("plain_absorbed", "plain_success", "plain_steps"):
                        r[k] = old[k]
                r["curriculum"] = kind
                r["training"] = how
                rows.append(r)
    if not rows:
        sys.exit(f"no */runs.csv under {out}: run scripts/reproduce-obstacles.sh")
    fields = header + ["sweep", "plain_absorbed", "plain_success", "plain_steps", "curriculum", "training"]
    tmp = out / "runs.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    tmp.replace(out / "runs.csv")

    cells = {}
    for r in rows:
        if r["training"] == "-":
            steps = f"{int(r['steps']) / 1e6:.1f}M RL"
        elif r["training"].startswith("RL, "):
            steps = f"{int(r['steps']) / 1e6:.1f}M {r['training']}"
        else:
            steps = r["training"]
        key = (r["preset"], int(r["swimmers"]), steps, r["curriculum"])
        cells.setdefault(key, []).append(r)
    mean = lambda rs, k: sum(float(r[k]) for r in rs) / len(rs)
    pct = lambda v: f"{100 * v:.0f}%" if round(100 * v, 6).is_integer() else f"{100 * v:.1f}%"
    lines = [
        "| map | N | training | map curriculum | seeds | policy absorbed | policy all-in (per seed) | policy steps "
        "| planner absorbed | planner all-in | planner steps | plain rule absorbed | plain rule all-in | plain rule steps |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    order = ["env-4-bend", "env-4-fork", "env-4-posts", "env-4-maze"]
    def training_order(t):
        # RL rows by their steps (3.0M before 10.0M), then the distilled ones by their
        # rounds (4 before 12).
        head = t.split("M", 1)[0]
        try:
            return (0, float(head), t)
        except ValueError:
            pass
        m = re.match(r"distilled, (\d+) rounds", t)
        return (1, float(m.group(1)) if m else 0.0, t)

    for key in sorted(
        cells,
        key=lambda k: (order.index(k[0]) if k[0] in order else 9, k[1], training_order(k[2]), k[3]),
    ):
        rs = sorted(cells[key], key=lambda r: int(r["seed"]))
        seeds = [(r["algo"], r["seed"]) for r in rs]
        if len(set(seeds)) != len(seeds):
            sweeps = sorted({r["sweep"] for r in rs})
            sys.exit(f"{', '.join(sweeps)}: the same seed in two sweeps of one row ({key})")
        per_seed = ", ".join(pct(float(r["eval_success"])) for r in rs)
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {len(rs)} "
            f"| {mean(rs, 'eval_absorbed'):.2f} | {pct(mean(rs, 'eval_success'))} ({per_seed}) | {mean(rs, 'eval_steps'):.0f} "
            f"| {mean(rs, 'baseline_absorbed'):.2f} | {pct(mean(rs, 'baseline_success'))} | {mean(rs, 'baseline_steps'):.0f} "
            f"| {mean(rs, 'plain_absorbed'):.2f} | {pct(mean(rs, 'plain_success'))} | {mean(rs, 'plain_steps'):.0f} |"
        )
    text = (
        "# Obstacles and vessels: learned policy, planning baseline, plain rule\n\n"
        "Produced by `scripts/reproduce-obstacles.sh` (RL) and `scripts/distill-obstacles.sh` (distilled) "
        "(this table: `python3 scripts/obstacles-table.py results/obstacles`). RL rows: RPO for the "
        "training steps shown, the env-4-* presets' own settings (ego-rays unless the training names another encoding, 2 parallel envs, the map's "
        "episode limit). Distilled rows: `trainer distill`, the planner's actions fitted by behaviour cloning "
        "and DAgger rounds (the same network and observation), with no RL or then fine-tuned by RPO (`trainer train --resume`) for the steps shown. Every run evaluated on 100 episodes (seeds disjoint from training); the planner "
        "(`controller::Planner`) and the plain nearest-free rule (`controller::Baseline`) on the same "
        "episodes. Means over seeds; all-in: share of episodes with every swimmer delivered; steps: mean "
        "episode length (a truncated episode counts the limit). Map curriculum: `--map-curriculum KIND` "
        "(`target`: targets first near the start along the vessel; `reverse`: the swarm first starting "
        "near the target region), every run evaluated on the map's own start and target region. "
        "Per-run figures: `runs.csv`.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    tmp = out / "table.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "table.md")
    print(text)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: obstacles-table.py OUT (e.g. results/obstacles)")
    main(Path(sys.argv[1]))
