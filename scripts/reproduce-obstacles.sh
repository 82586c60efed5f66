#!/usr/bin/env bash
# Rebuilds results/obstacles/ (README "Obstacles and vessels"). On every env-4-* map,
# env-2-omc's cells (RPO) trained with the preset's own settings (ego-rays, 2 parallel
# envs, the map's episode limit), 3 seeds each, every run evaluated on 100 episodes
# beside the planning baseline (controller::Planner) and the plain nearest-free rule:
#   - 16 swimmers, 1M steps, on all four maps (results/obstacles/<map>/);
#   - 25 swimmers, 1M steps, on bend and posts (the same folders);
#   - 16 swimmers, 3M steps, on fork (results/obstacles/fork-3m/) and one seed on
#     maze (results/obstacles/maze-3m/): does more training fix what 1M does not?
#   - 3M steps on posts (16 and 25, posts-3m/), fork with 25 (fork25-3m/) and bend
#     with 25 (bend-3m/), and the fork with 25 in the ego-path observation
#     (fork25-path-3m/, and 10M and 20M steps in fork25-path-10m/ and -20m/); the
#     bend with 25 for 10M steps (bend25-10m/);
#   - 10M steps in ego-path on posts and bend (16 and 25, 3 seeds) and one seed on
#     the maze (posts-path-10m/, posts25-path-10m/, bend16-path-10m/,
#     bend25-path-10m/, maze-path-10m/), and 20M steps on the maze with 3 seeds
#     (maze-path-20m/); 20M steps in ego-path on bend 25 and posts 16
#     (bend25-path-20m/, posts-path-20m/), the bend 25 with a step cost
#     (bend25-path-cost-20m/), and the maze in ego-path-lift (maze-lift-10m/) and with
#     the shaping along the vessel (maze-path-shaped-10m/, maze-lift-shaped-10m/);
#   - RPO's perturbation at 0.1 instead of 0.5 on the maze (10M and 20M steps), the
#     25-swimmer bend (20M) and 16-swimmer posts (10M) (maze-path-a01-10m/,
#     maze-path-a01-20m/, bend25-path-a01-20m/, posts-path-a01-10m/; seeds 4 and 5 of
#     the bend in bend25-path-a01-20m-s45/), and gamma 0.995 on the 25-swimmer bend, one seed
#     (bend25-path-g995-20m/);
#   - the maze with the two map curricula, 3M steps (maze-c/, maze-r/).
# Then results/obstacles/runs.csv (every run, the columns of results/runs.csv plus
# sweep, the plain rule's figures and the map curriculum), table.md (per cell: policy,
# planner and plain rule), and a figure-9 render of seed 1 of each map's 16-swimmer cell
# (its longest training), of the 25-swimmer bend at 3M steps and of the 25-swimmer fork
# at 20M steps, of the 16-swimmer bend at 10M steps in ego-path, of the 25-swimmer bend
# at 20M steps in ego-path with RPO's alpha at 0.1, and an RL maze policy's stall, with
# the walls drawn.
#
#   scripts/reproduce-obstacles.sh [JOBS]
#
# Resumable: finished runs under results/obstacles/*/runs/ are reused, not retrained,
# and a stopped run continues from its last checkpoint. TRAINER=path uses that binary
# instead of building one.
set -euo pipefail
jobs="${1:-1}"
case "$jobs" in
'' | *[!0-9]* | 0)
    echo "usage: $0 [JOBS] (a positive integer); got '$jobs'" >&2
    exit 2
    ;;
esac
cd "$(dirname "${BASH_SOURCE[0]}")/.."
trainer="${TRAINER:-}"
if [ -z "$trainer" ]; then
    cargo build --release -p trainer
    trainer=target/release/trainer
fi
out=results/obstacles
sweep() { # OUT_SUBDIR MAP CELLS [OPTIONS...]
    local dir="$1" map="$2" cells="$3"
    shift 3
    "$trainer" table --jobs "$jobs" --only "$cells" --preset "env-4-$map" --out "$out/$dir" "$@"
}
for m in bend fork posts maze; do
    sweep "$m" "$m" "env-2-omc n=16" --seeds 3
done
for m in bend posts; do
    sweep "$m" "$m" "env-2-omc" --seeds 3
done
sweep fork-3m fork "env-2-omc n=16" --seeds 3 --steps 3000000
sweep maze-3m maze "env-2-omc n=16" --seeds 1 --steps 3000000
# Does 3M steps fix posts (16 and 25) and 25 swimmers on fork and bend, as it fixed fork 16?
sweep posts-3m posts "env-2-omc" --seeds 3 --steps 3000000
sweep fork25-3m fork "env-2-omc n=25" --seeds 3 --steps 3000000
sweep bend-3m bend "env-2-omc n=25" --seeds 3 --steps 3000000
# And the fork with 25 in the path's frame (ego-path), where RL has the route in view.
sweep fork25-path-3m fork "env-2-omc n=25" --seeds 3 --steps 3000000 --encoding ego-path
# Its training return was still rising at 3M steps: 10M.
sweep fork25-path-10m fork "env-2-omc n=25" --seeds 3 --steps 10000000 --encoding ego-path
sweep fork25-path-20m fork "env-2-omc n=25" --seeds 3 --steps 20000000 --encoding ego-path
# Does longer training make the 25-swimmer bend faster than the planner, as on the fork?
sweep bend25-10m bend "env-2-omc n=25" --seeds 3 --steps 10000000
# The path's frame with 10M steps of RL on the maps where the planner is still ahead.
sweep posts-path-10m posts "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path
sweep posts25-path-10m posts "env-2-omc n=25" --seeds 3 --steps 10000000 --encoding ego-path
sweep bend16-path-10m bend "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path
sweep bend25-path-10m bend "env-2-omc n=25" --seeds 3 --steps 10000000 --encoding ego-path
sweep maze-path-10m maze "env-2-omc n=16" --seeds 1 --steps 10000000 --encoding ego-path
# RL learns the maze in the path's frame: 20M steps, 3 seeds.
sweep maze-path-20m maze "env-2-omc n=16" --seeds 3 --steps 20000000 --encoding ego-path
# 20M steps where the path's frame at 10M left the planner ahead: bend 25, posts 16;
# and the 25-swimmer bend with a cost of 0.01 per step.
sweep bend25-path-20m bend "env-2-omc n=25" --seeds 3 --steps 20000000 --encoding ego-path
sweep posts-path-20m posts "env-2-omc n=16" --seeds 3 --steps 20000000 --encoding ego-path
sweep bend25-path-cost-20m bend "env-2-omc n=25" --seeds 3 --steps 20000000 --encoding ego-path \
    --step-cost 0.01
# The maze in the lifted path frame (ego-path-lift: the frame does not flip at a wall's end
# as a swimmer touches the wall), 10M steps, 3 seeds.
sweep maze-lift-10m maze "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path-lift
# And with the shaping measured along the vessel, in ego-path and in ego-path-lift.
sweep maze-path-shaped-10m maze "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path \
    --shaping 0.01 --shaping-metric path
sweep maze-lift-shaped-10m maze "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path-lift \
    --shaping 0.01 --shaping-metric path
# RPO perturbs the action mean by U(-alpha, alpha) in every update; at the preset's 0.5 the
# policy's own noise stays large (0.5 rad on the bend). A smaller perturbation, 0.1: the
# maze (10M and 20M steps), the 25-swimmer bend (20M) and 16-swimmer posts (10M).
sweep maze-path-a01-10m maze "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path \
    --rpo-alpha 0.1
sweep maze-path-a01-20m maze "env-2-omc n=16" --seeds 3 --steps 20000000 --encoding ego-path \
    --rpo-alpha 0.1
sweep bend25-path-a01-20m bend "env-2-omc n=25" --seeds 3 --steps 20000000 --encoding ego-path \
    --rpo-alpha 0.1
# Two more seeds of that bend cell (seeds 4 and 5; the table merges them into its row).
sweep bend25-path-a01-20m-s45 bend "env-2-omc n=25" --seed 4 --seeds 2 --steps 20000000 \
    --encoding ego-path --rpo-alpha 0.1
sweep posts-path-a01-10m posts "env-2-omc n=16" --seeds 3 --steps 10000000 --encoding ego-path \
    --rpo-alpha 0.1
# A longer horizon on the 25-swimmer bend, one seed (it was slower, so no more were made).
sweep bend25-path-g995-20m bend "env-2-omc n=25" --seeds 1 --steps 20000000 --encoding ego-path \
    --gamma 0.995
# The maze with a map curriculum (--map-curriculum, README): targets first near the start
# along the vessel (maze-c), or the swarm first starting near the target region (maze-r);
# evaluated on the map's own start and targets.
sweep maze-c maze "env-2-omc n=16" --seeds 1 --steps 3000000 --map-curriculum target
sweep maze-r maze "env-2-omc n=16" --seeds 1 --steps 3000000 --map-curriculum reverse
python3 scripts/obstacles-table.py "$out"
# Seed 1 of each map's 16-swimmer cell, after its longest training.
for run in bend/runs/env-4-bend fork-3m/runs/env-4-fork posts-3m/runs/env-4-posts \
    maze-3m/runs/env-4-maze; do
    m="${run%%/*}"
    "$trainer" render --run "$out/$run-n16-rpo-s1" --out "$out/fig9_${m%-3m}.png"
done
# And the 25-swimmer bend after 3M steps.
"$trainer" render --run "$out/bend-3m/runs/env-4-bend-n25-rpo-s1" --out "$out/fig9_bend_n25.png"
# And the 25-swimmer fork after 20M steps in the path's frame.
"$trainer" render --run "$out/fork25-path-20m/runs/env-4-fork-n25-rpo-s1" --out "$out/fig9_fork_n25.png"
# And the 25-swimmer bend after 20M steps in the path's frame with RPO's alpha at 0.1.
"$trainer" render --run "$out/bend25-path-a01-20m/runs/env-4-bend-n25-rpo-s1" --out "$out/fig9_bend_n25_a01.png"
# And the 16-swimmer bend after 10M steps in the path's frame.
"$trainer" render --run "$out/bend16-path-10m/runs/env-4-bend-n16-rpo-s1" --out "$out/fig9_bend_path.png"
# And an RL maze policy's stall (seed 2 of the 20M-step ego-path runs, its first
# evaluation episode: two swimmers left at a wall's end).
"$trainer" render --run "$out/maze-path-20m/runs/env-4-maze-n16-rpo-s2" --out "$out/fig9_maze_rl_stall.png"
echo "reproduce-obstacles: done; see $out/"
