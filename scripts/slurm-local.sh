#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for tgpt's farm test and for
# trying `tgpt farm --submit` without a cluster: munged, slurmctld and
# slurmd from Debian's slurm-wlm 22.05 and munge, on localhost, with a
# generated slurm.conf (proctrack/linuxproc, task/none: no cgroups needed)
# and every file under one folder. Needs root (the daemons run as root).
#
#   scripts/slurm-local.sh start [DIR]   # default DIR: /tmp/tgpt-slurm
#   scripts/slurm-local.sh stop [DIR]
#   export SLURM_CONF=DIR/slurm.conf     # for sbatch, squeue, scontrol
#
# start waits until the node is idle and fails, printing the daemons' logs,
# when it does not get there within 60 s.
set -euo pipefail
cmd=${1:-}
dir=${2:-/tmp/tgpt-slurm}

stop() {
  for pid in "$dir"/slurmd.pid "$dir"/slurmctld.pid "$dir"/munged.pid; do
    [ -f "$pid" ] && kill "$(cat "$pid")" 2>/dev/null || true
  done
  sleep 1
  for pid in "$dir"/slurmd.pid "$dir"/slurmctld.pid "$dir"/munged.pid; do
    [ -f "$pid" ] && kill -9 "$(cat "$pid")" 2>/dev/null || true
    rm -f "$pid"
  done
}

case "$cmd" in
  start)
    for prog in munged slurmctld slurmd sinfo; do
      command -v "$prog" >/dev/null || { echo "slurm-local: error: $prog not found (apt-get install slurm-wlm munge)" >&2; exit 1; }
    done
    [ "$(id -u)" -eq 0 ] || { echo "slurm-local: error: needs root to run the daemons" >&2; exit 1; }
    stop
    rm -rf "$dir/state" "$dir/spool"
    mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
    chmod 700 "$dir/munge"
    if [ ! -f "$dir/munge/munge.key" ]; then
      dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
      chmod 400 "$dir/munge/munge.key"
    fi
    munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
      --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/munge.seed"
    node=$(hostname -s)
    cpus=$(nproc)
    mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
    cat > "$dir/slurm.conf" <<CONF
ClusterName=tgpt-local
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
SlurmctldPort=${TGPT_SLURMCTLD_PORT:-16817}
SlurmdPort=${TGPT_SLURMD_PORT:-16818}
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$SLURM_CONF"
    slurmd -f "$SLURM_CONF"
    for _ in $(seq 60); do
      if sinfo -h -o %T 2>/dev/null | grep -qx idle; then
        echo "slurm-local: node $node idle; export SLURM_CONF=$SLURM_CONF"
        exit 0
      fi
      sleep 1
    done
    echo "slurm-local: error: the node did not come up within 60 s" >&2
    tail -n 20 "$dir"/slurmctld.log "$dir"/slurmd.log "$dir"/munged.log >&2 || true
    stop
    exit 1
    ;;
  stop)
    stop
    ;;
  *)
    echo "usage: scripts/slurm-local.sh start|stop [DIR]" >&2
    exit 2
    ;;
esac
