#!/usr/bin/env bash
# A farm render on a one-node Slurm cluster started on this machine (docs/farm.md;
# issue 17 acceptance 2). Not part of CI: it installs packages and starts daemons.
#
# Usage (as root, from anywhere): farm/slurm-local.sh [SIZE] [TASKS] [FORMAT]
#   defaults: 8192 16 png — the bunny at SIZE², 1 sample per pixel.
#
# 1. installs slurm-wlm and munge from Debian's packages (apt) if missing;
# 2. starts munged, slurmctld and slurmd (one node, localhost, the machine's cores)
#    with a configuration and state in a temporary directory;
# 3. submits a TASKS-task array rendering the bands (farm/render-band.sh) and a
#    merge job that depends on it, and waits for both;
# 4. renders the same image in one process, compares the two files byte for byte,
#    and prints both wall times and whether the images are identical;
# 5. shuts the cluster down. Exits non-zero if the images differ or a job failed.
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-8192}
tasks=${2:-16}
format=${3:-png}
scene=scenes/bunny.toml
opts=(--width "$size" --height "$size" --samples 1)

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "installing slurm-wlm and munge (apt)…"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge >/dev/null
fi
cargo build --release -q
bin=target/release/scanrender

# Everything of this run — configuration, daemon state and logs, the parts and
# the images — under one directory inside the repository's target/ (ignored by
# git), removed when the images are identical and kept for a look otherwise.
work=$(mktemp -d "$PWD/target/slurm-local.XXXXXX")
host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
mkdir -p "$work/state" "$work/spool" "$work/parts"
export SLURM_CONF=$work/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=scanrender-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
# Start a job as soon as cores are free: the default waits up to 3 s to batch starts.
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF

munged_pid=
keep=1 # the run's directory (logs) stays unless the images are identical
stop() {
  # Only what this script started: the cluster through its own controller, munged by pid.
  scontrol shutdown >/dev/null 2>&1 || true
  for f in slurmctld.pid slurmd.pid; do
    if [ -f "$work/$f" ]; then
      p=$(cat "$work/$f")
      for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
      kill "$p" 2>/dev/null || true
    fi
  done
  [ -n "$munged_pid" ] && kill "$munged_pid" 2>/dev/null || true
  [ "$keep" = 0 ] && rm -rf "$work"
  return 0
}
trap stop EXIT

if ! munge -n </dev/null >/dev/null 2>&1; then
  mkdir -p /run/munge && chown munge:munge /run/munge
  runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
  for _ in $(seq 50); do [ -s /run/munge/munged.pid ] && break; sleep 0.1; done
  munged_pid=$(cat /run/munge/munged.pid)
fi
slurmctld
slurmd -N "$host"
for _ in $(seq 100); do
  sinfo -h -N -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
  sleep 0.2
done
sinfo -N -o '%N %c %T' | sed 's/^/slurm: /'

now() { date +%s.%N; }
out=$work/merged.$format
t0=$(now)
array=$(sbatch --parsable --array="0-$((tasks - 1))" --output="$work/band-%a.log" \
  farm/render-band.sh "$scene" "$tasks" "$work/parts" "${opts[@]}")
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --cpus-per-task="$cpus" --output="$work/merge.log" \
  --wrap="$bin merge --threads $cpus -o $out $work/parts/part-*.exr")
echo "submitted band array $array ($tasks tasks) and merge job $merge"
while squeue -h -j "$array,$merge" 2>/dev/null | grep -q .; do sleep 0.2; done
t1=$(now)
state=$(sacct -n -j "$merge" -o State 2>/dev/null | head -1 | tr -d ' ' || true)
if [ ! -f "$out" ]; then
  echo "the farm render failed (merge job $merge ${state:-gone}); logs in $work" >&2
  cat "$work/merge.log" >&2 2>/dev/null || true
  exit 1
fi

one=$work/one-process.$format
t2=$(now)
$bin render "$scene" "${opts[@]}" --threads "$cpus" --quiet -o "$one"
t3=$(now)
printf 'farm: %d-task Slurm array + merge, %s² %s: %.2f s wall\n' "$tasks" "$size" "$format" "$(echo "$t1 - $t0" | bc -l)"
printf 'one process (%d threads), %s² %s: %.2f s wall\n' "$cpus" "$size" "$format" "$(echo "$t3 - $t2" | bc -l)"
if cmp -s "$out" "$one"; then
  echo "the images are identical ($(stat -c %s "$one") bytes, sha256 $(sha256sum "$one" | cut -c1-16)…)"
  keep=0
else
  echo "the images DIFFER: $out vs $one" >&2
  exit 1
fi
