#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for trying `aviary batch slurm` and for the test
# suite (tests/batch.rs). Debian/Ubuntu, as root, no systemd needed.
#
#   scripts/slurm-local.sh start    install slurmctld, slurmd, slurm-client and munge if missing
#                                   (apt), write /etc/slurm/slurm.conf for this one node, start
#                                   munged, slurmctld and slurmd, wait until the node is idle
#   scripts/slurm-local.sh stop     stop the three daemons (by their pid files)
#   scripts/slurm-local.sh status   sinfo
#
# It refuses to touch a Slurm configuration it did not write (a real cluster's). Exit status 0
# means the cluster is up; otherwise the last line says why not (the test then prints SKIP).
set -euo pipefail

MARK="# written by aviary scripts/slurm-local.sh"
CONF=/etc/slurm/slurm.conf
RUN=/run/slurm
LOG=/var/log/slurm

say() { echo "slurm-local: $*"; }
die() { echo "slurm-local: $*" >&2; exit 1; }

pid_alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

# Responding and usable ("idle*" means not responding).
node_idle() { timeout 5 sinfo -h -o %t 2>/dev/null | grep -Eqx '(idle|mix|alloc)'; }

# A failed install is remembered for an hour so that a second caller (make test, then the test
# itself) does not wait for apt again.
FAILED=/tmp/aviary-slurm-install-failed

install_packages() {
  local missing=()
  command -v slurmctld >/dev/null || missing+=(slurmctld)
  command -v slurmd >/dev/null || missing+=(slurmd)
  command -v sbatch >/dev/null || missing+=(slurm-client)
  command -v munged >/dev/null || missing+=(munge)
  [ ${#missing[@]} -eq 0 ] && return 0
  command -v apt-get >/dev/null || die "Slurm is not installed and there is no apt-get to install it (${missing[*]})"
  if [ -n "$(find "$FAILED" -mmin -60 2>/dev/null)" ]; then
    die "installing Slurm failed less than an hour ago: $(cat "$FAILED") (delete $FAILED to retry)"
  fi
  say "installing ${missing[*]} (apt)"
  export DEBIAN_FRONTEND=noninteractive
  if ! timeout 180 apt-get update -qq >/dev/null; then
    echo "apt-get update failed (no network or no package mirror?)" >"$FAILED"
    die "$(cat "$FAILED")"
  fi
  if ! timeout 300 apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; then
    echo "apt-get install ${missing[*]} failed" >"$FAILED"
    die "$(cat "$FAILED")"
  fi
  rm -f "$FAILED"
}

start() {
  [ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons); run it with sudo"
  if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script: not touching a real cluster's configuration"
  fi
  if [ -f "$CONF" ] && pid_alive "$RUN/slurmctld.pid" && pid_alive "$RUN/slurmd.pid" && node_idle; then
    say "already running"
    return 0
  fi
  install_packages
  id munge >/dev/null 2>&1 || die "the munge package did not create the munge user"
  id slurm >/dev/null 2>&1 || die "the slurm packages did not create the slurm user"

  # munge: a key, its runtime folder, the daemon.
  mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
  if [ ! -s /etc/munge/munge.key ]; then
    if command -v mungekey >/dev/null; then mungekey --create --keyfile=/etc/munge/munge.key --force
    else dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none; fi
  fi
  chown munge:munge /etc/munge/munge.key /run/munge /var/lib/munge /var/log/munge
  chmod 400 /etc/munge/munge.key
  chmod 755 /run/munge
  if ! pid_alive /run/munge/munged.pid; then
    runuser -u munge -- /usr/sbin/munged || die "munged did not start"
  fi

  # slurm.conf for this one node (its line from slurmd -C).
  local host node
  host=$(hostname -s)
  node=$(slurmd -C | head -n 1)
  [[ "$node" == NodeName=* ]] || die "slurmd -C printed no node line: $node"
  mkdir -p /etc/slurm "$RUN" /var/spool/slurmctld /var/spool/slurmd "$LOG"
  chown slurm:slurm "$RUN" /var/spool/slurmctld "$LOG"
  cat >"$CONF.tmp" <<CONF
$MARK — a one-node cluster for trying aviary; remove this file to use your own.
ClusterName=aviary-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=slurm
SlurmctldPidFile=$RUN/slurmctld.pid
SlurmdPidFile=$RUN/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SlurmctldLogFile=$LOG/slurmctld.log
SlurmdLogFile=$LOG/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MailProg=/bin/true
ReturnToService=2
DependencyParameters=kill_invalid_depend
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  mv "$CONF.tmp" "$CONF"

  pid_alive "$RUN/slurmctld.pid" || slurmctld || die "slurmctld did not start (see $LOG/slurmctld.log)"
  pid_alive "$RUN/slurmd.pid" || slurmd || die "slurmd did not start (see $LOG/slurmd.log)"
  for _ in $(seq 1 60); do
    if node_idle; then
      say "started (one node, $host)"
      return 0
    fi
    sleep 1
  done
  die "the node did not become idle in 60 s: $(sinfo -h 2>&1 | head -n 2 | tr '\n' ' ')"
}

stop_pid() {
  local f=$1
  if pid_alive "$f"; then
    kill "$(cat "$f")"
    for _ in $(seq 1 20); do pid_alive "$f" || break; sleep 0.25; done
  fi
}

stop() {
  [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF" && die "$CONF was not written by this script: not stopping a real cluster"
  stop_pid "$RUN/slurmd.pid"
  stop_pid "$RUN/slurmctld.pid"
  stop_pid /run/munge/munged.pid
  say "stopped"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) sinfo ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
