#!/usr/bin/env bash
# An emulated Gigabit cluster on this machine, and one mpirun command run on it.
#
#   experiments/netns_cluster.sh [--hosts N] [--first-slots K] [--rate 1gbit] [--burst 64kb]
#       [--timeout SECONDS] [--mpirun mpirun] -- PROGRAM ARGS...
#
# Builds, as root, N "hosts" ns1..nsN, each a Linux network namespace with its own host name
# (a UTS namespace entered per process, so MPI_Get_processor_name tells them apart), joined by a
# veth pair each to a bridge in a hub namespace, like nodes on one switch. Every veth end is
# shaped by a token bucket (tc tbf, --rate, default 1gbit; --burst, default 16kb), in both
# directions, so a node sends and receives at most 1 Gbit/s each way and N-1 senders to one
# node share its downlink, as on a switch. The bucket is the only place where the emulation
# can be faster than the wire: with 64kb a whole 64 KiB message leaves at veth speed (we
# measured 235 MB/s one way), with 16kb (eleven 1500 B frames) every message from 64 KiB up
# goes at 106-116 MB/s, as on Gigabit Ethernet.
# The addresses (10.77.0.0/24, hub 10.77.0.254) exist only inside these namespaces.
#
# mpirun runs in the hub with -np N+K-1 (K ranks on ns1, default 1; the others one per host),
# MPI over TCP only (btl tcp,self: no shared memory, even between ranks of one host), and
# this script as its launch agent (--agent: enter the host's namespace and start the daemon
# there). mpi_yield_when_idle: busy-polling ranks would starve the kernel's softirq work on
# the shared cores and make every message pay milliseconds.
# btl_tcp_eager_limit = btl_tcp_rndv_eager_limit = 64 MiB: OpenMPI sends a message above the
# eager limit (64 KiB by default) by its rendezvous protocol, and two ranks exchanging such
# messages over TCP take turns: 6 MiB each way took 420 ms at 250 Mbit/s, twice the one-way
# time, in one piece or in 256 KiB pieces alike, while 65000 B pieces (eager) took 214 ms and
# plain TCP on one connection 8 MiB each way in 283 ms, as a full-duplex link does. Sent
# eagerly, fragments and tiles go both ways at once (215 ms). The direct send posts every
# receive before the frame, so an eager message finds its receive waiting.
# --bind-to none: every emulated host has its own daemon, and with 2 ranks OpenMPI binds each
# daemon's rank to core 0 of its "host", the same core of this machine: 2-rank frames took 1.9
# times the 3-rank ones.
#
# Everything it creates carries the prefix slgige-<pid>- and is removed on exit, on failure
# and on a signal, with the processes still running in those namespaces. The command is
# bounded by --timeout (default 900 s). Exit status: the command's; 2 on bad arguments; 77
# (skipped, with the reason on stderr) when namespaces cannot be made here (not root, no
# iproute2, no permission, no veth/bridge/tbf support).
set -euo pipefail

readonly SUBNET=10.77.0
readonly SELF="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"

die() { echo "netns_cluster: $*" >&2; exit 2; }
skip() { echo "netns_cluster: SKIP: $*" >&2; exit 77; }

# --agent HOST COMMAND...: what mpirun calls instead of ssh. Only hosts of the running cluster
# (prefix from the environment the cluster gave mpirun) are accepted.
agent() {
  local host="${1:-}"
  shift || true
  [[ "${SORTLAST_NETNS_PREFIX:-}" =~ ^slgige-[0-9]+-$ ]] ||
    die "--agent: SORTLAST_NETNS_PREFIX is not set by a running cluster"
  [[ "$host" =~ ^ns([1-9][0-9]?)$ ]] || die "--agent: unknown host '$host'"
  local ns="${SORTLAST_NETNS_PREFIX}${BASH_REMATCH[1]}"
  [[ -e "/run/netns/$ns" ]] || die "--agent: no namespace $ns"
  # The daemon's command line arrives as words that mpirun quoted for a remote shell.
  exec ip netns exec "$ns" unshare --uts sh -c 'hostname "$0" && exec sh -c "$1"' "$host" "$*"
}

if [[ "${1:-}" == "--agent" ]]; then
  shift
  agent "$@"
fi

hosts=2 first_slots=1 rate=1gbit burst=16kb timeout_s=900 mpirun=mpirun
while [[ $# -gt 0 ]]; do
  case "$1" in
    --hosts) hosts="${2:-}"; shift 2 || die "--hosts needs a value" ;;
    --first-slots) first_slots="${2:-}"; shift 2 || die "--first-slots needs a value" ;;
    --rate) rate="${2:-}"; shift 2 || die "--rate needs a value" ;;
    --burst) burst="${2:-}"; shift 2 || die "--burst needs a value" ;;
    --timeout) timeout_s="${2:-}"; shift 2 || die "--timeout needs a value" ;;
    --mpirun) mpirun="${2:-}"; shift 2 || die "--mpirun needs a value" ;;
    --) shift; break ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$SELF"; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
[[ $# -gt 0 ]] || die "no program after -- (see --help)"
[[ "$hosts" =~ ^[0-9]+$ && "$hosts" -ge 1 && "$hosts" -le 16 ]] ||
  die "--hosts must be an integer in [1, 16], got '$hosts'"
[[ "$first_slots" =~ ^[0-9]+$ && "$first_slots" -ge 1 && "$first_slots" -le 4 ]] ||
  die "--first-slots must be an integer in [1, 4], got '$first_slots'"
[[ "$timeout_s" =~ ^[0-9]+$ && "$timeout_s" -ge 1 && "$timeout_s" -le 7200 ]] ||
  die "--timeout must be an integer number of seconds in [1, 7200], got '$timeout_s'"
[[ "$rate" =~ ^[0-9]+(bit|kbit|mbit|gbit)$ ]] || die "--rate must be like 1gbit, got '$rate'"
[[ "$burst" =~ ^[0-9]+(b|kb|mb)$ ]] || die "--burst must be like 64kb, got '$burst'"

[[ "$(id -u)" == 0 ]] || skip "network namespaces need root (running as uid $(id -u))"
for tool in ip tc unshare timeout; do
  command -v "$tool" >/dev/null || skip "'$tool' not found (Debian: iproute2, util-linux, coreutils)"
done
command -v "$mpirun" >/dev/null || skip "'$mpirun' not found (bash bootstrap.sh build installs OpenMPI)"

readonly PREFIX="slgige-$$-"
readonly HUB="${PREFIX}hub"
created=()
errors=$(mktemp)

# Stops what still runs in our namespaces (their pids, never by name), then deletes them; the
# veth pairs and the bridge go with their namespaces. Safe to call twice.
cleanup() {
  local ns pid
  for ns in "${created[@]}"; do
    for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$pid" 2>/dev/null || true; done
  done
  for ns in "${created[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  created=()
  rm -f "$errors"
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP

# A failed `ip netns add` can still leave the name behind (seen in a chroot without /sys): it is
# deleted again, so that nothing of ours outlives the script. The failing step's message is in
# $errors for the reason the script gives.
add_namespace() {
  if ! ip netns add "$1" 2>"$errors"; then
    ip netns del "$1" 2>/dev/null || true
    return 1
  fi
  created+=("$1")
  ip -n "$1" link set lo up 2>"$errors"
}

# Egress shaping of one interface: tbf is what these kernels have (no netem).
shape() {
  ip netns exec "$1" tc qdisc add dev "$2" root tbf rate "$rate" burst "$burst" latency 5ms
}

add_namespace "$HUB" || skip "cannot create a usable network namespace ($(tr '\n' ' ' <"$errors"))"
ip -n "$HUB" link add br0 type bridge 2>/dev/null || skip "no bridge support in this kernel"
ip -n "$HUB" addr add "$SUBNET.254/24" dev br0
ip -n "$HUB" link set br0 up
for ((i = 1; i <= hosts; i++)); do
  ns="${PREFIX}$i"
  add_namespace "$ns" || skip "cannot create network namespace $ns ($(tr '\n' ' ' <"$errors"))"
  ip -n "$HUB" link add "r$i" type veth peer name eth0 netns "$ns" 2>/dev/null ||
    skip "no veth support in this kernel"
  ip -n "$HUB" link set "r$i" master br0 up
  ip -n "$ns" addr add "$SUBNET.$i/24" dev eth0
  ip -n "$ns" link set eth0 up
  shape "$ns" eth0 2>/dev/null || skip "tc tbf is not available (sch_tbf)"
  shape "$HUB" "r$i"
done

host_list="ns1:$first_slots"
for ((i = 2; i <= hosts; i++)); do host_list+=",ns$i:1"; done
ranks=$((hosts + first_slots - 1))
export SORTLAST_NETNS_PREFIX="$PREFIX"
echo "netns_cluster: $hosts hosts ($ranks ranks), $rate each way per host, burst $burst" >&2
status=0
timeout --kill-after=10 "$timeout_s" ip netns exec "$HUB" "$mpirun" --allow-run-as-root \
  -H "$host_list" -np "$ranks" --bind-to none \
  --mca plm_rsh_agent "$SELF --agent" \
  --mca btl tcp,self --mca btl_tcp_if_include "$SUBNET.0/24" \
  --mca oob_tcp_if_include "$SUBNET.0/24" --mca mpi_yield_when_idle 1 \
  --mca btl_tcp_eager_limit 67108864 --mca btl_tcp_rndv_eager_limit 67108864 \
  "$@" || status=$?
[[ $status -ne 124 ]] || echo "netns_cluster: the command took more than $timeout_s s; stopped" >&2
exit "$status"
