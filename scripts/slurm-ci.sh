#!/usr/bin/env bash
# Runs a small `trainer table` sweep as a Slurm job array on a one-node cluster that
# this script starts (Debian's munge, slurmctld and slurmd as plain background
# processes: no systemd here), merges it with --report-only, and checks that the
# merged runs.csv and table1.md equal the same sweep run locally, timing columns
# aside. Stops the cluster on exit, whatever happens.
#
# Usage: scripts/slurm-ci.sh [TRAINER_BINARY]   (default: target/release/trainer)
# Needs root (apt-get, daemons). See /work/shared/SLURM.md for the facts it follows.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
TRAINER=$(realpath "${1:-target/release/trainer}")
[ -x "$TRAINER" ] || { echo "slurm-ci: no trainer binary at $TRAINER" >&2; exit 1; }

say() { echo "slurm-ci: $*" >&2; }
fail() {
    say "FAILED: $*"
    exit 1
}

WORK=$(mktemp -d /tmp/slurm-ci.XXXXXX)
PIDS=()
cleanup() {
    local rc=$?
    # Slurm's daemons first, then munged (the other order makes slurmctld log
    # "Munge encode failed"); each by the PID recorded when it started.
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        kill "${PIDS[i]}" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "${PIDS[i]}" 2>/dev/null || break; sleep 0.1; done
        kill -9 "${PIDS[i]}" 2>/dev/null || true
    done
    if [ "$rc" -ne 0 ]; then
        for log in /var/log/slurm/*.console /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log "$WORK"/slurm/slurm/*.out; do
            [ -f "$log" ] && { say "--- tail of $log"; tail -n 20 "$log" >&2; }
        done
    fi
    rm -rf "$WORK"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Waits up to $1 seconds for the command after it to succeed.
wait_for() {
    local limit=$1
    shift
    local end=$((SECONDS + limit))
    until "$@" >/dev/null 2>&1; do
        [ "$SECONDS" -lt "$end" ] || return 1
        sleep 0.2
    done
}

# --- Packages ---------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null || ! command -v sbatch >/dev/null; then
    say "installing slurmctld, slurmd, slurm-client, munge"
    export DEBIAN_FRONTEND=noninteractive
    timeout 300 apt-get update -qq || fail "apt-get update"
    timeout 300 apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null \
        || fail "apt-get install slurmctld slurmd slurm-client munge"
fi

# --- Configuration ----------------------------------------------------------
HOST=$(hostname -s)
getent hosts "$HOST" >/dev/null || echo "127.0.0.1 $HOST" >>/etc/hosts
NODE_LINE=$(slurmd -C | head -n 1)
case "$NODE_LINE" in NodeName=*) ;; *) fail "slurmd -C printed no node line: $NODE_LINE" ;; esac
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
# Fresh state every time: no jobs or nodes left from an earlier run.
rm -rf /var/spool/slurmctld/* /var/spool/slurmd/* /run/slurmctld.pid /run/slurmd.pid
chown slurm:slurm /var/spool/slurmctld /var/log/slurm
chown munge:munge /run/munge
cat >/etc/slurm/slurm.conf <<EOF
# Written by scripts/slurm-ci.sh: a one-node cluster for CI.
ClusterName=swarmnav-ci
SlurmctldHost=$HOST
SlurmUser=slurm
AuthType=auth/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MailProg=/bin/true
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
$NODE_LINE State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF

# --- Start the daemons --------------------------------------------------------
if [ ! -f /etc/munge/munge.key ]; then
    mungekey --create
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
setpriv --reuid=munge --regid=munge --init-groups munged -F >/var/log/slurm/munged.console 2>&1 &
PIDS+=($!)
wait_for 20 sh -c 'munge -n | unmunge' || fail "munged did not come up"
slurmctld -D >/var/log/slurm/slurmctld.console 2>&1 &
PIDS+=($!)
slurmd -D >/var/log/slurm/slurmd.console 2>&1 &
PIDS+=($!)
idle() { sinfo -h -o %T | grep -qx idle; }
wait_for 60 idle || fail "the node did not become idle: $(sinfo -h -o '%T %E' 2>&1)"
say "cluster up: $(sinfo -h -o '%N %c CPUs %T')"

# --- The sweep, locally and as a job array -------------------------------------
# 2 cells (env-0 n=9, PPO and RPO) x 2 seeds = 4 runs; with the ego encoding they learn
# within these few steps, so the returns compared are fractions that differ by seed.
SWEEP=(--only env-0-n9- --seeds 2 --steps 4096 --num-steps 512 --eval-episodes 5 --encoding ego)
cd "$WORK"
"$TRAINER" table --out local "${SWEEP[@]}" --jobs 2 >/dev/null 2>local.log || { cat local.log >&2; fail "local sweep"; }
"$TRAINER" table --out slurm "${SWEEP[@]}" --sbatch sweep.sbatch 2>/dev/null >/dev/null || fail "--sbatch"
grep -q '^#SBATCH --array=0-3$' sweep.sbatch || fail "the script is not a 4-task array: $(cat sweep.sbatch)"
JOB=$(sbatch --parsable sweep.sbatch) || fail "sbatch"
JOB=${JOB%%;*}
say "submitted job array $JOB"
end=$((SECONDS + 300))
while [ -n "$(squeue -h -j "$JOB" 2>/dev/null)" ]; do
    [ "$SECONDS" -lt "$end" ] || fail "job $JOB still queued or running after 300 s: $(squeue -j "$JOB")"
    sleep 0.5
done
for k in 0 1 2 3; do
    info=$(scontrol -o show job "${JOB}_$k" 2>&1) || fail "no record of task $k: $info"
    grep -q 'JobState=COMPLETED' <<<"$info" && grep -q 'ExitCode=0:0' <<<"$info" \
        || fail "task $k did not complete: $(grep -o 'JobState=[^ ]*\|ExitCode=[^ ]*' <<<"$info" | tr '\n' ' ')"
done
say "4 array tasks completed"
# Resubmitting is safe: every run is finished, nothing trains again.
before=$(md5sum slurm/runs/*/checkpoint.bin)
"$TRAINER" table --out slurm "${SWEEP[@]}" --cell 0 --jobs 1 >/dev/null 2>&1 || fail "rerunning cell 0"
[ "$before" = "$(md5sum slurm/runs/*/checkpoint.bin)" ] || fail "rerunning a finished cell changed a checkpoint"
"$TRAINER" table --out slurm "${SWEEP[@]}" --report-only >/dev/null 2>merge.log || { cat merge.log >&2; fail "--report-only merge"; }

# --- Compare, timing aside --------------------------------------------------------
# runs.csv: every column but the last (train_seconds). table1.md: the header paragraph
# (jobs, training and wall time) and the last column of each row (train time per run).
# The column is found by name in the header: runs.csv gains columns as the sweep learns
# new figures, and train_seconds stays the last.
header=$(head -n 1 local/runs.csv)
col=$(tr , '\n' <<<"$header" | grep -n -x train_seconds | cut -d: -f1)
[ -n "$col" ] || fail "runs.csv has no train_seconds column: $header"
[ "$col" -eq "$(tr , '\n' <<<"$header" | wc -l)" ] || fail "train_seconds is not runs.csv's last column: $header"
strip_csv() { cut -d, -f1-$((col - 1)) "$1"; }
strip_md() { grep -v '^Produced by' "$1" | sed -E 's/\| [0-9.]+ s \|$/|/'; }
[ "$(wc -l <local/runs.csv)" -eq 5 ] || fail "local runs.csv has $(($(wc -l <local/runs.csv) - 1)) runs, not 4"
diff <(strip_csv local/runs.csv) <(strip_csv slurm/runs.csv) >&2 || fail "runs.csv differs between the local and the Slurm sweep"
diff <(strip_md local/table1.md) <(strip_md slurm/table1.md) >&2 || fail "table1.md differs between the local and the Slurm sweep"
say "the Slurm sweep's merged runs.csv and table1.md equal the local sweep's"
echo "slurm-ci: 1 passed, 0 failed"
