#!/usr/bin/env bash
# make test-slurm: run docs/phasemag-array.sbatch on a real one-node Slurm cluster started on
# this machine, stitch the chunks with docs/phasemag-stitch.sh, and check the result against a
# single run (tests/shard.rs, slurm_job_array_equals_single_run).
#
# Installs Debian's slurm-wlm and munge when missing; starts munged as the munge user with a
# fresh key, slurmctld and slurmd as root with a minimal slurm.conf (this host as the only node,
# proctrack/linuxproc, task/none, three "gpu" generic resources backed by stand-in files, state and
# spool under a temporary directory, private ports); submits a 3-task array for a small
# synthetic clip; waits for it; and stops every daemon it started, by pid, however it exits.
# Needs root (or password-less sudo). Where that or the packages cannot be had, it says so loudly
# and skips, unless PHASEMAG_REQUIRE_SLURM=1 (then that is a failure); PHASEMAG_SKIP_SLURM=1
# skips it on purpose. Once the daemons can be started, any failure fails.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${PHASEMAG:-$root/target/release/phasemag}
say() { echo "test-slurm: $*" >&2; }

if [ "${PHASEMAG_SKIP_SLURM:-0}" = 1 ]; then
    say "SKIPPED (PHASEMAG_SKIP_SLURM=1)"
    exit 0
fi
cannot() {
    if [ "${PHASEMAG_REQUIRE_SLURM:-0}" = 1 ]; then
        say "FAILED: $*"
        exit 1
    fi
    say "SKIPPED, NOT TESTED: $* (PHASEMAG_REQUIRE_SLURM=1 makes this a failure)"
    exit 0
}
if [ "$(id -u)" != 0 ]; then
    if command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
        exec sudo -n --preserve-env=PATH,HOME,CARGO_HOME,RUSTUP_HOME,XDG_RUNTIME_DIR,PHASEMAG,PHASEMAG_REQUIRE_SLURM bash "$0" "$@"
    fi
    cannot "starting slurmctld, slurmd and munged needs root (or password-less sudo)"
fi
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    command -v apt-get >/dev/null || cannot "slurm-wlm and munge are missing and this is not Debian/Ubuntu"
    say "installing slurm-wlm and munge"
    { apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null; } \
        || cannot "apt-get could not install slurm-wlm and munge"
fi
[ -x "$BIN" ] || { say "no phasemag binary at $BIN (run cargo build --release)"; exit 1; }

T=$(mktemp -d /tmp/phasemag-slurm.XXXXXX)
chmod 755 "$T"
pids=()
ok=0
cleanup() {
    for p in "${pids[@]}"; do
        kill "$p" 2>/dev/null || true
    done
    for p in "${pids[@]}"; do
        for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$p" 2>/dev/null || true
    done
    if [ "$ok" != 1 ]; then
        say "FAILED; logs:"
        for f in "$T"/*.log "$T"/*.out "$T"/munge/munged.log; do
            [ -f "$f" ] && { echo "== $f" >&2; tail -n 30 "$f" >&2; }
        done
    fi
    rm -rf "$T"
}
trap cleanup EXIT

# munge: fresh key, private socket, run as the munge user.
mkdir -p "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chown -R munge:munge "$T/munge"
chmod 700 "$T/munge"
chmod 400 "$T/munge/munge.key"
sock="$T/munge/munge.socket"
setpriv --reuid=munge --regid=munge --clear-groups /usr/sbin/munged -F --force \
    --key-file="$T/munge/munge.key" --socket="$sock" --pid-file="$T/munge/munged.pid" \
    --log-file="$T/munge/munged.log" --seed-file="$T/munge/munged.seed" &
pids+=($!)
for _ in $(seq 100); do [ -S "$sock" ] && break; sleep 0.1; done
munge -S "$sock" -n | unmunge -S "$sock" >/dev/null || { say "munged does not answer"; exit 1; }

node=$(hostname -s)
base=$((20000 + $$ % 20000))
mkdir -p "$T/state" "$T/spool"
cat > "$T/slurm.conf" <<CONF
ClusterName=phasemag-test
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
MailProg=/bin/true
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
GresTypes=gpu
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1024 Gres=gpu:3 State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
# Three stand-in "gpu" devices (harmless character devices; task/none constrains nothing, so
# the tasks share lavapipe or the real GPU).
cat > "$T/gres.conf" <<CONF
NodeName=$node Name=gpu File=/dev/null
NodeName=$node Name=gpu File=/dev/zero
NodeName=$node Name=gpu File=/dev/full
CONF
export SLURM_CONF="$T/slurm.conf"

/usr/sbin/slurmctld -D -c -f "$SLURM_CONF" >"$T/slurmctld.out" 2>&1 &
pids+=($!)
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
scontrol ping | grep -q UP || { say "slurmctld did not come up"; exit 1; }
/usr/sbin/slurmd -D -f "$SLURM_CONF" -N "$node" >"$T/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 150); do
    state=$(sinfo -h -n "$node" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.2
done
[ "$state" = idle ] || { say "node $node is '$state', not idle"; exit 1; }
say "one-node cluster up on $node (slurmctld :$base, slurmd :$((base + 1)), $(nproc) CPUs, 3 gpu gres)"

# A small clip, magnified as a 3-task job array and as one run.
"$BIN" synth "$T/clip" --width 96 --height 64 --box 24 --p2p 1 --frames 120 >/dev/null
opts=(--alpha 5 --band 3,10 --pyramid octave --order 1)
warmup=45
# (The script asks for 4 CPUs per task; this node has $(nproc), so ask for 1 here.)
job=$(sbatch --parsable --array=0-2 --cpus-per-task=1 --chdir="$T" --output="$T/task-%a.log" \
    --export=ALL,PHASEMAG="$BIN",WARMUP=$warmup,XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}" \
    "$root/docs/phasemag-array.sbatch" "$T/clip" "$T/out" "${opts[@]}")
say "submitted job array $job"
for i in $(seq 1200); do
    [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break
    if [ "$i" = 60 ] && ! squeue -h -j "$job" -o %T | grep -qv PENDING; then
        say "job array $job still pending after 30 s: $(squeue -h -j "$job" -o %r | sort -u | tr '\n' ' ')"
        scontrol show node "$node" | grep -i "state\|reason" >&2 || true
        exit 1
    fi
    sleep 0.5
done
[ -z "$(squeue -h -j "$job")" ] || { say "job array $job still queued or running after 10 minutes"; exit 1; }
for k in 0 1 2; do
    grep -q "frames" "$T/task-$k.log" || { say "task $k left no log"; exit 1; }
    [ -d "$T/out/chunk_$k" ] || { say "task $k wrote no chunk"; exit 1; }
done
stitch=$(sbatch --parsable --chdir="$T" --output="$T/stitch.log" \
    --wrap "$root/docs/phasemag-stitch.sh $T/out")
for _ in $(seq 240); do
    [ -z "$(squeue -h -j "$stitch" 2>/dev/null)" ] && break
    sleep 0.5
done
grep -q "stitched 120 frames" "$T/stitch.log" || { say "stitching failed"; exit 1; }
"$BIN" magnify "$T/clip" -o "$T/single" "${opts[@]}" --temporal butterworth 2>/dev/null
say "job array done; comparing the stitched output with a single run"
PHASEMAG_SLURM_COMPARE="$T/out/magnified:$T/single" \
    cargo test --release -q --test suite -- --ignored --exact shard::slurm_job_array_equals_single_run --nocapture
ok=1
say "passed: a 3-task Slurm job array equals one run"
