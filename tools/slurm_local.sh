#!/usr/bin/env bash
# A one-node Slurm cluster on 127.0.0.1 for the tests of `rl2 reproduce --executor slurm`
# (tests/slurm.rs): `tools/slurm_local.sh start` writes /etc/slurm/slurm.conf for this
# host and starts munged, slurmctld and slurmd; `stop` stops the three daemons it
# started (by the pid files it wrote). Needs root and Debian's slurm-wlm and munge
# (`apt-get install -y slurm-wlm munge`: Slurm 22.05 on Debian 12).
#
# Choices, measured on a 2-core Debian 12 VM: proctrack/linuxproc and task/none because
# there is no systemd/cgroup delegation in a container, and no cgroup.conf at all (22.05
# does not know CgroupPlugin=disabled, and slurmd then refuses to start); accounting off
# (sacct answers "accounting storage is disabled", so rl2 reads status from squeue);
# sched_interval=1 and MinJobAge=10 so a test sees its jobs start and leave the queue
# within seconds instead of the defaults' minute.
set -euo pipefail

STATE=${RL2_SLURM_STATE:-/var/spool/rl2-slurm}
CONF=/etc/slurm/slurm.conf

write_conf() {
  local host cpus mem
  # Never overwrite a real cluster's configuration.
  if [ -f "$CONF" ] && ! head -1 "$CONF" | grep -q "tools/slurm_local.sh"; then
    echo "error: $CONF exists and was not written by this script; not touching it" >&2
    exit 1
  fi
  host=$(hostname -s)
  # What slurmd itself detects, so the node is never drained for a mismatch.
  cpus=$(slurmd -C | sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' | head -1)
  mem=$(slurmd -C | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' | head -1)
  mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d" "$STATE/log"
  cat >"$CONF" <<EOF
# Written by tools/slurm_local.sh: one node on 127.0.0.1 for rl2's tests.
ClusterName=rl2local
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=1
MinJobAge=10
ReturnToService=2
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
NodeName=${host} NodeAddr=127.0.0.1 CPUs=${cpus:-1} RealMemory=${mem:-1000} State=UNKNOWN
PartitionName=debug Nodes=${host} Default=YES MaxTime=INFINITE State=UP
EOF
}

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start() {
  for tool in munged slurmctld slurmd sbatch; do
    command -v "$tool" >/dev/null || {
      echo "error: $tool not found; install it with: apt-get install -y slurm-wlm munge" >&2
      exit 1
    }
  done
  write_conf
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    runuser -u munge -- /usr/sbin/munged
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
  fi
  munge -n | unmunge >/dev/null || { echo "error: munged did not start" >&2; exit 1; }
  running "$STATE/slurmctld.pid" || slurmctld
  running "$STATE/slurmd.pid" || slurmd
  # The node must be idle before a test submits (ReturnToService=2 clears a DOWN left
  # by an earlier stop).
  for _ in $(seq 100); do
    state=$(sinfo --noheader --format=%t 2>/dev/null | head -1 || true)
    case "$state" in idle|mix|alloc) echo "slurm: node $(hostname -s) $state"; return 0 ;; esac
    sleep 0.2
  done
  echo "error: the Slurm node did not come up (state '${state:-none}'); see $STATE/log/" >&2
  exit 1
}

stop() {
  for d in slurmd slurmctld; do
    if running "$STATE/$d.pid"; then kill "$(cat "$STATE/$d.pid")"; fi
  done
  if [ -f /run/munge/munged.pid ] && kill -0 "$(cat /run/munge/munged.pid)" 2>/dev/null; then
    kill "$(cat /run/munge/munged.pid)"
  fi
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
