#!/usr/bin/env bash
# The distilled map policies of issue 12 (README "Obstacles and vessels", "Distilling the
# map planner"): `trainer distill` on an env-4-* map fits the actor (ego-rays, the RL runs'
# network) to the map planner's actions (controller::Planner), with DAgger rounds, and no
# RL; each run is evaluated on its seed's 100 evaluation episodes, the RL runs' of the same
# seed, beside the planner and the plain rule. Sweeps, 3 seeds each:
#   - posts, 16 and 25 swimmers, 10 rounds (results/obstacles/posts-distill/);
#   - fork, 25 swimmers, 10 rounds (fork25-distill/);
#   - the same fork runs fine-tuned by RPO for 3M steps (fork25-tuned/): each distilled
#     again from fork25-distill's labels (the same actor, with the fine-tuning's --steps),
#     then `trainer train --resume` with a critic warm-up of 10 iterations; and for 6M
#     steps (fork25-tuned-6m/);
#   - the maze with 16 and 25 swimmers and the fork with 25 in the `ego-path` observation
#     (the frame follows the planner's path: sim::obs::Encoding::EgoPath), 4 rounds
#     (maze-path/, maze25-path/, fork25-path/), and the maze runs with 8 rounds
#     (maze-path8/, maze25-path8/: the 4-round runs' labels, then 4 more rounds);
#   - the ego-path fork runs fine-tuned by RPO for 3M steps as above
#     (fork25-path-tuned/, from fork25-path's labels);
#   - the 16-swimmer maze in ego-path with 8 rounds whose training episodes are steered
#     with 0.2 rad of noise, the labels the planner's noiseless actions
#     (maze-path8-noise/, `trainer distill --steer-noise 0.2`), the same with 25 swimmers
#     (maze25-path8-noise/), and the 16-swimmer runs with 12 rounds
#     (maze-path12-noise/: the 8-round runs' labels, then 4 more rounds);
#   - posts in ego-path with 10 rounds and the same noise, 16 and 25 swimmers
#     (posts-path10-noise/, posts25-path10-noise/);
#   - the maze as maze-path8-noise/ and maze25-path8-noise/ but in the sorted path frame
#     (`--encoding ego-path-sorted`; maze-sorted8-noise/, maze25-sorted8-noise/);
#   - posts taught by the search among the walls instead of the map planner
#     (`--map-teacher search`), in the sorted path frame (`--encoding ego-path-sorted`),
#     4 rounds with the same noise, 16 and 25 swimmers (posts-search4/, posts25-search4/),
#     and the 16-swimmer runs with 8 rounds (posts-search8/: the 4-round runs' labels,
#     then 4 more rounds).
# (The maze in ego-rays and in the world frame is not here: README "Distilling the map
# planner" says why and gives the commands of the two runs tried.)
# Then each sweep's runs.csv (scripts/distilled-runs.py) and results/obstacles/runs.csv and
# table.md (scripts/obstacles-table.py, with the RL sweeps of reproduce-obstacles.sh), and
# figure-9 renders of the 16-swimmer posts policy of seed 1 (fig9_posts_distilled.png) and
# of the 8-round ego-path maze policy of seed 1 (fig9_maze_path.png).
#
#   scripts/distill-obstacles.sh [SWEEP...]     (default: all of them)
#
# Resumable: a run with its eval.json is not made again. TRAINER=path uses that binary
# instead of building one; JOBS (default 1) labels on that many threads (the same runs).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
trainer="${TRAINER:-}"
if [ -z "$trainer" ]; then
    cargo build --release -q -p trainer
    trainer=target/release/trainer
fi
jobs="${JOBS:-1}"
out=results/obstacles
# Further `trainer distill` options of the next sweep (set around a `sweep` call);
# settings.json lists them.
extra=()
settings() { # DIR ROUNDS RL_STEPS(empty: none) PRESET SWIMMERS [ENCODING]: DIR/settings.json
    local rl="" enc="" opts=""
    [ -n "$3" ] && rl="$(printf '\n  "rl_steps": %s,' "$3")"
    [ -n "${6:-}" ] && enc="$(printf '\n  "encoding": "%s",' "$6")"
    if [ ${#extra[@]} -gt 0 ]; then
        opts="$(printf '"%s", ' "${extra[@]}")"
        opts="$(printf '\n  "options": [%s],' "${opts%, }")"
    fi
    mkdir -p "$1/runs"
    printf '{\n  "distill_rounds": %s,%s%s%s\n  "preset": "%s",\n  "swimmers": "%s",\n  "seeds": 3\n}\n' \
        "$2" "$rl" "$enc" "$opts" "$4" "$5" >"$1/settings.json.tmp"
    mv "$1/settings.json.tmp" "$1/settings.json"
}
sweep() { # SWEEP ROUNDS ENCODING(-: the preset's) PRESET SWIMMERS... (with the options in `extra`)
    local name="$1" rounds="$2" encoding="$3" preset="$4"
    shift 4
    local dir="$out/$name" enc=()
    [ "$encoding" != - ] && enc=(--encoding "$encoding")
    settings "$dir" "$rounds" "" "$preset" "$*" "${enc[1]:-}"
    for n in "$@"; do
        for seed in 1 2 3; do
            local run="$dir/runs/$preset-n$n-rpo-s$seed"
            [ -f "$run/eval.json" ] && continue
            echo "distill-obstacles: $run ($rounds rounds)" >&2
            "$trainer" distill --preset "$preset" --swimmers "$n" --algo rpo --seed "$seed" \
                --rounds "$rounds" --distill-jobs "$jobs" --out "$run" --force "${enc[@]}" \
                "${extra[@]}"
            "$trainer" eval --run "$run" >/dev/null
        done
    done
    python3 scripts/distilled-runs.py "$dir"
}
tuned() { # SWEEP FROM_SWEEP ROUNDS STEPS ENCODING(-: the preset's) PRESET SWIMMERS
    local name="$1" from="$2" rounds="$3" steps="$4" encoding="$5" preset="$6" n="$7"
    local dir="$out/$name" enc=()
    [ "$encoding" != - ] && enc=(--encoding "$encoding")
    settings "$dir" "$rounds" "$steps" "$preset" "$n" "${enc[1]:-}"
    for seed in 1 2 3; do
        local run="$dir/runs/$preset-n$n-rpo-s$seed"
        [ -f "$run/eval.json" ] && continue
        echo "distill-obstacles: $run ($rounds rounds, then $steps RL steps)" >&2
        if [ ! -f "$run/policy.rs" ]; then
            "$trainer" distill --preset "$preset" --swimmers "$n" --algo rpo --seed "$seed" \
                --rounds "$rounds" --steps "$steps" --distill-jobs "$jobs" --force --out "$run" \
                --labels-from "$out/$from/runs/$preset-n$n-rpo-s$seed" "${enc[@]}"
            "$trainer" train --resume "$run" --critic-warmup 10 --no-progress
        fi
        "$trainer" eval --run "$run" >/dev/null
    done
    python3 scripts/distilled-runs.py "$dir"
}
longer() { # SWEEP FROM_SWEEP ROUNDS ENCODING PRESET SWIMMERS: FROM_SWEEP's runs with more
    # rounds (their rounds' labels taken, the rest labelled: the run a fresh distillation
    # with ROUNDS would write, bit for bit, for less compute); the options in `extra` must
    # be FROM_SWEEP's (`--labels-from` refuses labels made otherwise)
    local name="$1" from="$2" rounds="$3" encoding="$4" preset="$5" n="$6"
    local dir="$out/$name"
    settings "$dir" "$rounds" "" "$preset" "$n" "$encoding"
    for seed in 1 2 3; do
        local run="$dir/runs/$preset-n$n-rpo-s$seed"
        [ -f "$run/eval.json" ] && continue
        echo "distill-obstacles: $run ($rounds rounds)" >&2
        "$trainer" distill --preset "$preset" --swimmers "$n" --algo rpo --seed "$seed" \
            --encoding "$encoding" --rounds "$rounds" --distill-jobs "$jobs" --force --out "$run" \
            --labels-from "$out/$from/runs/$preset-n$n-rpo-s$seed" "${extra[@]}"
        "$trainer" eval --run "$run" >/dev/null
    done
    python3 scripts/distilled-runs.py "$dir"
}
selected=" $* "
want() { [ "$selected" = "  " ] || [[ "$selected" == *" $1 "* ]]; }
want posts-distill && sweep posts-distill 10 - env-4-posts 16 25
want fork25-distill && sweep fork25-distill 10 - env-4-fork 25
want maze-path && sweep maze-path 4 ego-path env-4-maze 16
want fork25-path && sweep fork25-path 4 ego-path env-4-fork 25
want maze25-path && sweep maze25-path 4 ego-path env-4-maze 25
want fork25-tuned && tuned fork25-tuned fork25-distill 10 3000000 - env-4-fork 25
want fork25-tuned-6m && tuned fork25-tuned-6m fork25-distill 10 6000000 - env-4-fork 25
want fork25-path-tuned && tuned fork25-path-tuned fork25-path 4 3000000 ego-path env-4-fork 25
want maze-path8 && longer maze-path8 maze-path 8 ego-path env-4-maze 16
want maze25-path8 && longer maze25-path8 maze25-path 8 ego-path env-4-maze 25
# The sweeps whose training episodes are steered with 0.2 rad of noise.
noisy() { # FUNCTION ARGS...: FUNCTION ARGS with --steer-noise 0.2 in `extra`
    extra=(--steer-noise 0.2)
    "$@"
    extra=()
}
want maze-path8-noise && noisy sweep maze-path8-noise 8 ego-path env-4-maze 16
want maze25-path8-noise && noisy sweep maze25-path8-noise 8 ego-path env-4-maze 25
want maze-path12-noise && noisy longer maze-path12-noise maze-path8-noise 12 ego-path env-4-maze 16
want posts-path10-noise && noisy sweep posts-path10-noise 10 ego-path env-4-posts 16
want posts25-path10-noise && noisy sweep posts25-path10-noise 10 ego-path env-4-posts 25
want maze-sorted8-noise && noisy sweep maze-sorted8-noise 8 ego-path-sorted env-4-maze 16
want maze25-sorted8-noise && noisy sweep maze25-sorted8-noise 8 ego-path-sorted env-4-maze 25
# The sweeps taught by the search among the walls (trainer::plan::Planner::on_map: each
# candidate held on copies of the state, then rolled out under the map planner for up
# to HORIZON steps), its straight-in candidates off, the training episodes steered with
# 0.2 rad of noise, in the sorted path frame. With 16 swimmers a horizon of 120 steps
# searches as well as 500 on tuning episodes, with 25 it does not (README).
searched() { # HORIZON FUNCTION ARGS...: FUNCTION ARGS taught by the search
    extra=(--steer-noise 0.2 --map-teacher search --horizon "$1" --straight-in 0)
    shift
    "$@"
    extra=()
}
want posts-search4 && searched 120 sweep posts-search4 4 ego-path-sorted env-4-posts 16
want posts25-search4 && searched 500 sweep posts25-search4 4 ego-path-sorted env-4-posts 25
want posts-search8 && searched 120 longer posts-search8 posts-search4 8 ego-path-sorted env-4-posts 16
python3 scripts/obstacles-table.py "$out"
# A figure-9 render of seed 1 of the distilled 16-swimmer posts policy, walls drawn.
run="$out/posts-distill/runs/env-4-posts-n16-rpo-s1"
[ -f "$run/checkpoint.bin" ] && "$trainer" render --run "$run" --out "$out/fig9_posts_distilled.png"
# And of the 8-round ego-path maze policy of seed 1.
run="$out/maze-path8/runs/env-4-maze-n16-rpo-s1"
[ -f "$run/checkpoint.bin" ] && "$trainer" render --run "$run" --out "$out/fig9_maze_path.png"
echo "distill-obstacles: done; see $out/table.md"
