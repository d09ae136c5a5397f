#!/usr/bin/env bash
# Slurm check (issue 21): a one-node Slurm cluster on this machine runs the array job that
# `ferret slurm` writes for the smoke suite in 4 shards, then its merge job; the merged
# results must equal a single-process run of the same suite (sorted episodes.jsonl).
#
# Needs root and apt-get (Debian's slurm-wlm and munge); says SKIPPED otherwise. Stops the
# daemons it started and removes its folder on exit, whatever happens.
#
# FERRET=path/to/ferret picks the binary (default: the debug one `cargo test` built under
# CARGO_TARGET_DIR or target/).
set -euo pipefail
cd "$(dirname "$0")/../.."

if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "slurm check: SKIPPED (needs root and apt-get to install slurm-wlm and munge)"
    exit 0
fi
if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
    echo "slurm check: installing slurm-wlm and munge from Debian's packages"
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge; } >/tmp/ferret-slurm-apt.log 2>&1; then
        echo "slurm check: SKIPPED (apt-get could not install slurm-wlm and munge; see /tmp/ferret-slurm-apt.log)"
        exit 0
    fi
fi

FERRET="${FERRET:-${CARGO_TARGET_DIR:-target}/debug/ferret}"
FERRET="$(cd "$(dirname "$FERRET")" && pwd)/$(basename "$FERRET")"
if [ ! -x "$FERRET" ]; then
    echo "slurm check: FAILED (no ferret binary at $FERRET; run cargo test or set FERRET)"
    exit 1
fi

W="$(mktemp -d /tmp/ferret-slurm.XXXXXX)"
PIDS=()
cleanup() {
    for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
    sleep 1
    for pid in "${PIDS[@]}"; do kill -9 "$pid" 2>/dev/null || true; done
    rm -rf "$W"
}
trap cleanup EXIT
mkdir -p "$W/state" "$W/spool" "$W/munge"

# munge with its own key, socket and files, so a system munged is left alone.
dd if=/dev/urandom of="$W/munge/munge.key" bs=1024 count=1 status=none
chmod 0400 "$W/munge/munge.key"
SOCKET="$W/munge/munge.socket"
munged --force --foreground --key-file="$W/munge/munge.key" --socket="$SOCKET" \
    --pid-file="$W/munge/munged.pid" --log-file="$W/munge/munged.log" \
    --seed-file="$W/munge/munged.seed" >/dev/null 2>&1 &
PIDS+=($!)

PORT=$((17000 + RANDOM % 1000))
CPUS="$(nproc)"
cat >"$W/slurm.conf" <<CONF
ClusterName=ferretcheck
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCKET
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$W/state
SlurmdSpoolDir=$W/spool
SlurmctldPidFile=$W/slurmctld.pid
SlurmdPidFile=$W/slurmd.pid
SlurmctldLogFile=$W/slurmctld.log
SlurmdLogFile=$W/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
NodeName=ferretnode NodeHostname=$(hostname) NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=1024 State=UNKNOWN
PartitionName=check Nodes=ferretnode Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$W/slurm.conf"
for _ in $(seq 50); do [ -S "$SOCKET" ] && break; sleep 0.1; done
slurmctld -D -i -f "$SLURM_CONF" >"$W/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -N ferretnode -f "$SLURM_CONF" >"$W/slurmd.out" 2>&1 &
PIDS+=($!)
up=""
for _ in $(seq 60); do
    if sinfo -h -N -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then up=1; break; fi
    sleep 1
done
if [ -z "$up" ]; then
    echo "slurm check: FAILED (the one-node cluster did not come up)"
    tail -n 20 "$W/slurmctld.log" "$W/slurmd.log" 2>/dev/null || true
    exit 1
fi
echo "slurm check: one-node cluster up ($(sinfo -h -o '%P %D %c %T'))"

# The reference: one process.
"$FERRET" run smoke --no-report --out "$W/single" >/dev/null 2>"$W/single.err"

# The job: 4 shards as an array, the merge after them.
"$FERRET" slurm smoke --shards 4 --cpus 1 --time 00:20:00 --partition check --ferret "$FERRET" --out "$W/job" >"$W/slurm.out"
cat "$W/slurm.out"
SUBMIT="$(tail -n 1 "$W/slurm.out")"
eval "$SUBMIT" >"$W/submit.out"
cat "$W/submit.out"
MERGE_ID="$(grep -o '[0-9]\+' "$W/submit.out" | tail -n 1)"
state=""
for _ in $(seq 600); do
    state="$(sacct -n -X -j "$MERGE_ID" -o State 2>/dev/null | head -n 1 | tr -d ' ' || true)"
    # Without accounting, sacct says nothing: squeue lists the job while it is not done.
    if [ -z "$state" ] && ! squeue -h -j "$MERGE_ID" 2>/dev/null | grep -q .; then
        state="DONE"
    fi
    case "$state" in COMPLETED|DONE|FAILED|CANCELLED*|TIMEOUT) break ;; esac
    sleep 1
done
if [ ! -f "$W/job/merged/episodes.jsonl" ]; then
    echo "slurm check: FAILED (the merge job wrote nothing; state ${state:-unknown})"
    tail -n 20 "$W/job/logs/"*.log "$W/slurmctld.log" 2>/dev/null || true
    exit 1
fi
echo "slurm check: array tasks and merge finished; logs:"
for f in "$W/job/logs/"*.log; do echo "  $(basename "$f"): $(grep -c . "$f") lines"; done
sort "$W/single/episodes.jsonl" >"$W/single.sorted"
sort "$W/job/merged/episodes.jsonl" >"$W/merged.sorted"
shards="$(for k in 0 1 2 3; do f="$W/job/shards/$k/episodes.jsonl"; if [ -f "$f" ]; then wc -l <"$f"; else echo 0; fi; done | tr '\n' ' ')"
if cmp -s "$W/single.sorted" "$W/merged.sorted"; then
    echo "slurm check: PASSED — merged results of 4 array tasks (episodes per shard: ${shards% }) equal the single-process run ($(grep -c . "$W/single.sorted") episodes, md5 $(md5sum <"$W/merged.sorted" | cut -c1-12))"
else
    echo "slurm check: FAILED (merged results differ from the single-process run)"
    diff "$W/single.sorted" "$W/merged.sorted" | head -n 5
    exit 1
fi
