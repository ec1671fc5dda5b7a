#!/usr/bin/env bash
# Usage: slurm_test.sh FASTCAL PYTHON SOURCE_DIR
# scripts/slurm/ on a real single-node SLURM (Debian's slurm-wlm and munge): installs
# them if missing (apt-get, as root), starts munged, slurmctld and slurmd itself on
# loopback with a configuration in a temporary directory, submits a 3-task array of
# the small layout plus the merge (scripts/slurm/submit.sh), waits with a bounded
# timeout, checks that the merged database is identical bit for bit to a
# single-process build (scripts/compare_databases.py), checks that a task killed
# mid-shard and requeued resumes from its journal, and that a merge with a missing
# shard fails with a message and writes nothing. Stops the daemons it started.
# Exits 0 with a "SKIP:" message (the ctest SKIP_REGULAR_EXPRESSION) when the daemons
# cannot be started here.
set -uo pipefail
fastcal=$(cd "$(dirname "$1")" && pwd)/$(basename "$1") python=$2 src=$(cd "$3" && pwd)
work=$(mktemp -d /tmp/fastcal-slurm.XXXXXX)
chmod 755 "$work"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null; done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2> /dev/null || break; sleep 0.1; done
    kill -9 "$p" 2> /dev/null
  done
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; for f in "$work"/log/*.log "$work"/out*/*.log; do [ -f "$f" ] && { echo "== $f"; tail -20 "$f"; }; done >&2; exit 1; }
skip() { echo "SKIP: $*"; for f in "$work"/log/*.log; do [ -f "$f" ] && { echo "== $f"; tail -10 "$f"; }; done; exit 0; }
# wait_for SECONDS COMMAND...: polls COMMAND every 0.5 s; 1 on timeout.
wait_for() { local t=$1; shift; for _ in $(seq $((t * 2))); do "$@" > /dev/null 2>&1 && return 0; sleep 0.5; done; return 1; }

# 0. The packages.
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
  if [ "$(id -u)" -eq 0 ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends slurm-wlm munge > "$work/apt.log" 2>&1 ||
      skip "slurm-wlm/munge are not installed and apt-get could not install them ($(tail -1 "$work/apt.log"))"
  else
    skip "slurm-wlm/munge are not installed and this is not root (run scripts/install.sh)"
  fi
fi
[ "$(id -u)" -eq 0 ] || skip "the single-node SLURM of this test runs its daemons as root; not root here"

# 1. munged on a private socket.
mkdir -p "$work"/{munge,log,spool,state,out,single}
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 700 "$work/munge"; chmod 400 "$work/munge/munge.key"
sock=$work/munge/munge.socket
/usr/sbin/munged --foreground --force --key-file="$work/munge/munge.key" --socket="$sock" --pid-file="$work/munge/munged.pid" \
  --seed-file="$work/munge/munge.seed" --log-file="$work/log/munged.log" > "$work/log/munged.out" 2>&1 &
pids+=($!)
wait_for 10 test -S "$sock" || skip "munged did not start ($(tail -2 "$work/log/munged.log" 2> /dev/null))"
echo x | munge --socket="$sock" | unmunge --socket="$sock" > /dev/null 2>&1 || skip "munge cannot encode/decode a credential"

# 2. slurmctld and slurmd on loopback, ports chosen free.
free_port() { "$python" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
node=$(hostname -s)
cpus=$(nproc)
export SLURM_CONF=$work/slurm.conf
cat > "$SLURM_CONF" << CONF
ClusterName=fastcaltest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$sock
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=5
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=600
KillWait=5
JobRequeue=1
NodeName=$node NodeAddr=127.0.0.1 NodeHostname=$node CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
/usr/sbin/slurmctld -D -i -f "$SLURM_CONF" > "$work/log/slurmctld.out" 2>&1 &
pids+=($!)
wait_for 20 scontrol ping || skip "slurmctld did not answer within 20 s"
/usr/sbin/slurmd -D -f "$SLURM_CONF" -N "$node" > "$work/log/slurmd.out" 2>&1 &
pids+=($!)
node_idle() { sinfo -h -N -o '%T' | grep -Eq '^(idle|mixed|allocated)'; }
wait_for 30 node_idle || skip "slurmd did not register (node state: $(sinfo -h -N -o '%T' 2> /dev/null))"
echo "single-node SLURM up: $(sinfo -h -o '%P %a %D %T %C')"
# A trivial job first: if even that cannot run, this machine cannot run jobs (skip).
jid=$(sbatch --parsable --output="$work/log/hello.log" --wrap="echo hello") || skip "sbatch refused a trivial job"
job_done() { [ -z "$(squeue -h -j "$1" 2> /dev/null)" ]; }
wait_for 60 job_done "$jid" || skip "a trivial job did not finish within 60 s"
grep -q hello "$work/log/hello.log" || skip "a trivial job ran but wrote nothing"

# 3. A single-process build of the small layout (the reference).
build_args="--layout small --temperatures-c 10:10:30"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
t0=$(date +%s.%N)
# shellcheck disable=SC2086
"$fastcal" -q build $build_args --threads 2 --out "$work/single/small.h5" || fail "the single-process build failed"
t1=$(date +%s.%N)

# 4. The array of 3 shards plus the merge.
read -r array merge < <(FASTCAL=$fastcal "$src/scripts/slurm/submit.sh" 3 "$work/out" --cpus-per-task=1 -- $build_args) ||
  fail "submit.sh failed"
echo "submitted array $array and merge $merge"
wait_for 600 job_done "$merge" || fail "the merge job did not finish within 600 s ($(squeue -h 2>&1))"
t2=$(date +%s.%N)
[ -e "$work/out/merged.h5" ] || fail "no merged database (see the logs)"
grep -q "merged 3 shards" "$work/out/merge.log" || fail "the merge job did not verify the merge"
/usr/bin/env "$python" "$src/scripts/compare_databases.py" "$work/single/small.h5" "$work/out/merged.h5" ||
  fail "the merged database differs from the single-process build"
echo "array + merge: identical to the single-process build; single process $(awk "BEGIN{print $t1 - $t0}") s, array+merge $(awk "BEGIN{print $t2 - $t1}") s"

# 5. A task killed mid-shard and requeued resumes from its journal.
mkdir -p "$work/out2"
export FASTCAL=$fastcal FASTCAL_OUT_DIR=$work/out2 FASTCAL_BUILD_ARGS="$build_args --snapshot-interval-s 1"
jid=$(sbatch --parsable --export=ALL --array=1-1 --output="$work/out2/shard_%a.log" "$src/scripts/slurm/shard.sbatch") || fail "sbatch shard"
journal_has_entries() { [ -s "$work/out2/shard_1_of_1.h5.journal" ] && [ "$(stat -c %s "$work/out2/shard_1_of_1.h5.journal")" -gt 100000 ]; }
wait_for 300 journal_has_entries || fail "the shard task wrote no journal within 300 s"
scontrol requeue "${jid}_1" || fail "scontrol requeue failed"
# SLURM holds a requeued job for a while (reason BeginTime); release it now.
job_pending() { squeue -h -j "$jid" -o '%T' | grep -q PENDING; }
wait_for 30 job_pending && scontrol update JobId="${jid}_1" StartTime=now > /dev/null 2>&1
wait_for 600 job_done "$jid" || fail "the requeued shard did not finish within 600 s"
grep -q "resuming from" "$work/out2/shard_1.log" || fail "the requeued task did not resume from its journal: $(cat "$work/out2/shard_1.log")"
grep -Eq "[1-9][0-9]* resumed" "$work/out2/shard_1.log" || fail "the resumed task reused no entry: $(tail -3 "$work/out2/shard_1.log")"
"$python" "$src/scripts/compare_databases.py" "$work/single/small.h5" "$work/out2/shard_1_of_1.h5" ||
  fail "the requeued-and-resumed shard differs from the single-process build"
echo "requeue mid-shard: resumed ($(grep -Eo "[0-9]+ resumed" "$work/out2/shard_1.log" | tail -1)), result identical"

# 6. A merge with a missing shard: a clear error, no merged file.
mkdir -p "$work/out3"
cp "$work/out/shard_1_of_3.h5" "$work/out/shard_3_of_3.h5" "$work/out3/"
FASTCAL_OUT_DIR=$work/out3 FASTCAL_SHARDS=3 bash "$src/scripts/slurm/merge.sbatch" > "$work/out3/merge.log" 2>&1 &&
  fail "a merge with a missing shard succeeded"
grep -q "shard 2/3 is missing" "$work/out3/merge.log" || fail "a missing shard gave no clear message: $(cat "$work/out3/merge.log")"
[ ! -e "$work/out3/merged.h5" ] || fail "a failed merge left a merged file"
echo "missing shard: $(tail -1 "$work/out3/merge.log")"
echo "PASS"
