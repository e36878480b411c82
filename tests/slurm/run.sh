#!/usr/bin/env bash
# A one-node SLURM cluster on localhost, and a two-point parameter sweep run on it through
# the project's SLURM profile (snakemake --workflow-profile profiles/slurm).
#
#   tests/slurm/run.sh            install (if needed), start the cluster, run the sweep, check
#                                 with sacct that its jobs ran as SLURM jobs and ended
#                                 COMPLETED, stop the cluster; exit 0 only if all of that worked
#   tests/slurm/run.sh --check    only tell whether this machine can run the test: exit 0 if
#                                 the packages are installed or installable, 77 if not (not
#                                 root, no apt-get, the package registry unreachable)
#
# Exit status: 0 success, 77 cannot install the packages here (tests/test_slurm.py skips),
# anything else a failure. Debian's packages: slurm-wlm (slurmctld, slurmd, sbatch, sacct),
# slurmdbd with mariadb-server (sacct needs the accounting database), munge (authentication).
#
# Everything the cluster writes (keys, configuration, state, logs, the database, a copy of
# the repository in which the sweep runs) lives in $RICH_OCP_SLURM_DIR
# (default /tmp/rich-ocp-slurm), which is wiped at the start; the daemons use their own
# sockets and ports (RICH_OCP_SLURM_PORT_BASE, default 16817: slurmctld, +1 slurmd,
# +2 slurmdbd, +3 MariaDB), not the system's. A trap stops every daemon it started on any
# exit, so the script is idempotent and leaves nothing running.
#
# Container-friendly choices (no systemd, no cgroups): ProctrackType=proctrack/linuxproc,
# TaskPlugin=task/none, JobAcctGatherType=jobacct_gather/linux, all daemons as root.

set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
D="${RICH_OCP_SLURM_DIR:-/tmp/rich-ocp-slurm}"
PORT="${RICH_OCP_SLURM_PORT_BASE:-16817}"
CTL_PORT=$PORT
SLURMD_PORT=$((PORT + 1))
DBD_PORT=$((PORT + 2))
DB_PORT=$((PORT + 3))
SYS_CONF=/etc/slurm/slurm.conf
CLUSTER=richocp
ACCOUNT=richocp
PARTITION=main
PACKAGES=(slurm-wlm slurmdbd munge mariadb-server)
BINARIES=(slurmctld slurmd slurmdbd sbatch sacct sacctmgr sinfo munged mungekey mariadbd mariadb-install-db)

say() { printf '[slurm-test %s] %s\n' "$(date +%H:%M:%S)" "$*"; }
fail() { say "FAIL: $*"; exit 1; }
skip() { say "SKIP: $*"; exit 77; }

have_binaries() {
    local b
    for b in "${BINARIES[@]}"; do
        command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || return 1
    done
}

# ---------------------------------------------------------------------------------------
# 1. packages: installed already, or installable (root, apt-get, a reachable registry)
# ---------------------------------------------------------------------------------------
can_install() {
    have_binaries && return 0
    [ "$(id -u)" = 0 ] || { echo "not root: cannot apt-get install ${PACKAGES[*]}"; return 1; }
    command -v apt-get >/dev/null 2>&1 || { echo "no apt-get on this machine"; return 1; }
    if ! timeout 120 apt-get update -qq >/dev/null 2>&1; then
        echo "apt-get update failed (no network or no package registry)"
        return 1
    fi
    local p cand
    for p in "${PACKAGES[@]}"; do
        cand="$(apt-cache policy "$p" 2>/dev/null | awk '/Candidate:/ {print $2}')"
        if [ -z "$cand" ] || [ "$cand" = "(none)" ]; then
            echo "package $p is not available from apt"
            return 1
        fi
    done
}

install_packages() {
    have_binaries && { say "packages already installed"; return 0; }
    say "apt-get install ${PACKAGES[*]}"
    # do not let the packages' maintainer scripts start the system's daemons
    local policy=/usr/sbin/policy-rc.d made_policy=0
    if [ ! -e "$policy" ]; then
        printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && made_policy=1
    fi
    local rc=0
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${PACKAGES[@]}" \
        >"$D/apt-install.log" 2>&1 || rc=$?
    [ "$made_policy" = 1 ] && rm -f "$policy"
    [ "$rc" = 0 ] || { tail -20 "$D/apt-install.log"; fail "apt-get install failed (exit $rc)"; }
    have_binaries || fail "installed ${PACKAGES[*]} but some of ${BINARIES[*]} are missing"
}

if [ "${1:-}" = "--check" ]; then
    if why="$(can_install)"; then echo "ok: can run the SLURM test"; exit 0; fi
    echo "$why"
    exit 77
fi
[ $# -eq 0 ] || { echo "usage: $0 [--check]" >&2; exit 2; }

T0=$(date +%s)
if ! why="$(can_install)"; then skip "$why"; fi
# one run at a time on this machine (the ports, the state directory, /etc/slurm/slurm.conf)
exec 9>"$D.lock"
flock -w 1200 9 || fail "another run of this test holds $D.lock"

# ---------------------------------------------------------------------------------------
# 2. a clean state directory; the trap stops whatever this script started
# ---------------------------------------------------------------------------------------
PIDFILES=()
stop_pidfile() {  # stop the daemon whose pid is in $1 (only if it is still that daemon)
    local f="$1" pid
    [ -s "$f" ] || return 0
    pid="$(cat "$f" 2>/dev/null || true)"
    [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null || return 0
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.2; done
    kill -9 "$pid" 2>/dev/null || true
}
stop_cluster() {
    local i
    for ((i = ${#PIDFILES[@]} - 1; i >= 0; i--)); do stop_pidfile "${PIDFILES[$i]}"; done
}
# a previous run killed before its trap ran: stop its daemons (known by their pid files)
for f in slurmd slurmctld slurmdbd mariadb munged; do stop_pidfile "$D/run/$f.pid"; done
on_exit() {
    local rc=$?
    trap - EXIT INT TERM
    if [ -n "${SWEEP_PID:-}" ]; then kill "$SWEEP_PID" 2>/dev/null || true; fi
    if command -v scancel >/dev/null 2>&1 && [ -f "$D/etc/slurm.conf" ] && [ -s "$D/run/slurmctld.pid" ]; then
        SLURM_CONF="$D/etc/slurm.conf" timeout 10 scancel --user="$(id -un)" >/dev/null 2>&1 || true
    fi
    stop_cluster
    if [ -n "${LINKED:-}" ] && [ -L "$SYS_CONF" ] && [ "$(readlink "$SYS_CONF")" = "$D/etc/slurm.conf" ]; then
        rm -f "$SYS_CONF"
    fi
    if [ "$rc" != 0 ] && [ "$rc" != 77 ] && [ -d "$D/log" ]; then
        for f in "$D"/log/*.log; do
            [ -s "$f" ] && { echo "----- tail of $f"; tail -15 "$f"; }
        done
    fi
    say "cluster stopped; exit $rc after $(( $(date +%s) - T0 )) s"
    exit "$rc"
}
trap on_exit EXIT
trap 'exit 130' INT TERM

rm -rf "$D"
mkdir -p "$D"/{etc,run,log,state,spool,munge,mysql,repo}
chmod 755 "$D" "$D/munge"
install_packages

export SLURM_CONF="$D/etc/slurm.conf"
MUNGE_SOCKET="$D/munge/munge.socket"
NODE="$(hostname -s)"
read -r NCPU REALMEM < <(slurmd -C | awk '/^NodeName/ {
    for (i = 1; i <= NF; i++) { split($i, kv, "="); v[kv[1]] = kv[2] } print v["CPUs"], v["RealMemory"] }')
[ -n "${NCPU:-}" ] && [ -n "${REALMEM:-}" ] || fail "slurmd -C did not report CPUs and RealMemory"
MEM=$((REALMEM * 9 / 10))  # leave some memory to the system

wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...: until COMMAND succeeds
    local n="$1" what="$2" end; shift 2
    end=$((SECONDS + n))
    while [ "$SECONDS" -lt "$end" ]; do
        timeout 10 "$@" >/dev/null 2>&1 && return 0
        sleep 0.3
    done
    fail "timed out after $n s waiting for $what"
}

# ---------------------------------------------------------------------------------------
# 3. munge
# ---------------------------------------------------------------------------------------
say "munged (key $D/munge/munge.key)"
mungekey --create --keyfile "$D/munge/munge.key" >/dev/null
chmod 400 "$D/munge/munge.key"
PIDFILES+=("$D/run/munged.pid")
munged --force --key-file "$D/munge/munge.key" --socket "$MUNGE_SOCKET" --pid-file "$D/run/munged.pid" \
    --log-file "$D/log/munged.log" --seed-file "$D/munge/munged.seed"
wait_for 10 "munged" sh -c "munge --socket '$MUNGE_SOCKET' -n | unmunge --socket '$MUNGE_SOCKET'"

# ---------------------------------------------------------------------------------------
# 4. MariaDB (its own data directory and port) for slurmdbd, which feeds sacct
# ---------------------------------------------------------------------------------------
say "mariadbd (127.0.0.1:$DB_PORT)"
mariadb-install-db --no-defaults --user=root --datadir="$D/mysql/data" --skip-test-db \
    --auth-root-authentication-method=normal >"$D/log/mariadb-install.log" 2>&1 \
    || fail "mariadb-install-db failed (see $D/log/mariadb-install.log)"
PIDFILES+=("$D/run/mariadb.pid")
mariadbd --no-defaults --user=root --datadir="$D/mysql/data" --socket="$D/mysql/mysqld.sock" \
    --port="$DB_PORT" --bind-address=127.0.0.1 --pid-file="$D/run/mariadb.pid" \
    --log-error="$D/log/mariadb.log" --skip-grant-tables --innodb-buffer-pool-size=64M &
wait_for 60 "MariaDB" mariadb --no-defaults --socket="$D/mysql/mysqld.sock" -u root -e "select 1"

# ---------------------------------------------------------------------------------------
# 5. slurm.conf, slurmdbd.conf; slurmdbd, slurmctld, slurmd
# ---------------------------------------------------------------------------------------
cat >"$D/etc/slurmdbd.conf" <<EOF
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
DbdHost=localhost
DbdPort=$DBD_PORT
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$DB_PORT
StorageUser=root
StorageLoc=slurm_acct_db
LogFile=$D/log/slurmdbd.log
PidFile=$D/run/slurmdbd.pid
EOF
chmod 600 "$D/etc/slurmdbd.conf"

cat >"$SLURM_CONF" <<EOF
ClusterName=$CLUSTER
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$CTL_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/run/slurmctld.pid
SlurmdPidFile=$D/run/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
# no systemd and no cgroups in a container
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=2
# accounting through slurmdbd, so that sacct reports the jobs
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=$DBD_PORT
# with slurmdbd, the munge socket for the accounting connections (ours, not the system's)
AccountingStoragePass=$MUNGE_SOCKET
AccountingStoreFlags=job_comment
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
MinJobAge=600
KillWait=5
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$NCPU RealMemory=$MEM State=UNKNOWN
# the sweep's jobs must land in the partition and account they ask for, not the defaults
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
PartitionName=$PARTITION Nodes=$NODE Default=NO MaxTime=INFINITE State=UP
EOF

# Snakemake's jobstep executor runs each job's command with srun, from an environment
# without SLURM_CONF: that srun reads the default path, /etc/slurm/slurm.conf, which points
# to this configuration while the test runs (the trap removes the link). A configuration
# of the machine's own there is left alone: the test cannot run then.
if [ -L "$SYS_CONF" ] && [[ "$(readlink "$SYS_CONF")" == "$D/"* ]]; then
    rm -f "$SYS_CONF"  # ours, from a run that was killed
fi
[ ! -e "$SYS_CONF" ] && [ ! -L "$SYS_CONF" ] \
    || fail "$SYS_CONF exists (this machine's own SLURM configuration): not replacing it"
mkdir -p "$(dirname "$SYS_CONF")"
ln -s "$SLURM_CONF" "$SYS_CONF"
LINKED=1

say "slurmdbd (port $DBD_PORT)"
PIDFILES+=("$D/run/slurmdbd.pid")
slurmdbd  # reads slurmdbd.conf beside $SLURM_CONF
wait_for 60 "slurmdbd" sacctmgr -n list cluster
say "cluster $CLUSTER, account $ACCOUNT"
sacctmgr -i add cluster "$CLUSTER" >/dev/null
sacctmgr -i add account "$ACCOUNT,other" cluster="$CLUSTER" description="rich_ocp test" organization=rich_ocp >/dev/null
sacctmgr -i add user "$(id -un)" account="other,$ACCOUNT" defaultaccount=other cluster="$CLUSTER" >/dev/null

say "slurmctld (port $CTL_PORT), slurmd (node $NODE, $NCPU CPUs, $MEM MB)"
PIDFILES+=("$D/run/slurmctld.pid")
slurmctld -i
PIDFILES+=("$D/run/slurmd.pid")
wait_for 30 "slurmctld" scontrol ping
slurmd -N "$NODE"
wait_for 60 "node $NODE idle" sh -c "sinfo -h -N -o '%T' | grep -qx idle"
sinfo
# a first job through the whole chain: sbatch -> slurmd -> slurmdbd -> sacct
# srun inside the job without SLURM_CONF, as snakemake's jobstep executor runs it
JOB=$(sbatch --parsable -J probe -o "$D/log/probe.out" --wrap "env -u SLURM_CONF srun -n1 true")
wait_for 60 "probe job $JOB to end in sacct" sh -c \
    "sacct -n -X -P -j $JOB -o State | grep -qE '^(COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_ME)'"
STATE="$(sacct -n -X -P -j "$JOB" -o State)"
[ "$STATE" = COMPLETED ] || { cat "$D/log/probe.out"; fail "probe job $JOB ended $STATE"; }
say "probe job $JOB COMPLETED: the cluster works ($(( $(date +%s) - T0 )) s)"

# ---------------------------------------------------------------------------------------
# 6. the two-point sweep through profiles/slurm, in a copy of the repository
# ---------------------------------------------------------------------------------------
if command -v rich-ocp >/dev/null 2>&1 && command -v snakemake >/dev/null 2>&1; then
    BIN="$(dirname "$(command -v snakemake)")"
else
    [ -x "$REPO/.venv/bin/snakemake" ] || (cd "$REPO" && uv sync --quiet) \
        || fail "no snakemake: run this from \`uv run\`, or install uv"
    BIN="$REPO/.venv/bin"
fi
export PATH="$BIN:$PATH"  # the jobs (sbatch --export=ALL) call rich-ocp from this environment
export MUJOCO_GL="${MUJOCO_GL:-egl}"
W="$D/repo"
for f in Snakefile workflow configs profiles; do cp -r "$REPO/$f" "$W/"; done
cat >"$W/configs/slurm_test_sweep.yaml" <<'EOF'
# tests/slurm/run.sh: two points, one of them with a workspace job of its own (quick sizes)
sweep:
  grid:
    pen.radius: [0.0045, 0.005]
EOF
cd "$W"
SINCE="$(date +%Y-%m-%dT%H:%M:%S)"
say "snakemake sweep --workflow-profile profiles/slurm (in $W)"
set +e
# account and partition as docs/slurm.md says to give them for a real cluster; quicker
# status checks than a real cluster wants
"$BIN/snakemake" sweep --workflow-profile profiles/slurm \
    --default-resources slurm_account="$ACCOUNT" slurm_partition="$PARTITION" mem_mb=4096 runtime=120 \
    --slurm-init-seconds-before-status-checks 2 --seconds-between-status-checks 2 \
    --configfile configs/quick.yaml configs/slurm_test_sweep.yaml >"$D/log/snakemake.log" 2>&1 &
SWEEP_PID=$!
wait "$SWEEP_PID"
RC=$?
SWEEP_PID=
set -e
grep -E "external jobid|SLURM run ID" "$D/log/snakemake.log" || true
if [ "$RC" != 0 ]; then
    tail -60 "$D/log/snakemake.log"
    fail "snakemake exited with $RC (log: $D/log/snakemake.log)"
fi
say "snakemake finished ($(( $(date +%s) - T0 )) s)"

# the jobs it ran on the cluster: the rules of its "Job stats" table but the local one
EXPECTED="$(awk '/^Job stats:/ {on = 1; next} on && /^total/ {exit}
    on && NF == 2 && $2 ~ /^[0-9]+$/ && $1 != "sweep" {print $1, $2}' "$D/log/snakemake.log" | sort)"
[ -n "$EXPECTED" ] || fail "no job stats in the snakemake log"
N_EXPECTED="$(awk '{n += $2} END {print n}' <<<"$EXPECTED")"

# ---------------------------------------------------------------------------------------
# 7. sacct: every job of the sweep ran as a SLURM job and ended COMPLETED
# ---------------------------------------------------------------------------------------
FORMAT=JobID,JobName%36,Comment%60,Partition,Account,AllocCPUS,ReqMem,Elapsed,State,ExitCode
sacct_lines() { sacct -X -P -n --starttime "$SINCE" -o "$FORMAT" | grep -v '|probe|' || true; }
LINES=""
for _ in $(seq 30); do  # slurmdbd may record a job's end a moment after snakemake saw it
    LINES="$(sacct_lines)"
    if [ "$(grep -c . <<<"$LINES")" -ge "$N_EXPECTED" ] && ! grep -qvE '\|COMPLETED\|0:0$' <<<"$LINES"; then
        break
    fi
    sleep 1
done
say "sacct -X -P --starttime $SINCE -o $FORMAT:"
tr ',' '|' <<<"$FORMAT" | sed -E 's/%[0-9]+//g'
echo "$LINES"
GOT="$(cut -d'|' -f3 <<<"$LINES" | sed -E 's/^rule_//; s/_wildcards_.*$//' \
    | sort | uniq -c | awk '{print $2, $1}' | sort)"
[ "$GOT" = "$EXPECTED" ] || fail "sacct's jobs per rule:
$GOT
differ from the jobs snakemake ran on the cluster:
$EXPECTED"
BAD="$(grep -vE '\|COMPLETED\|0:0$' <<<"$LINES" || true)"
[ -z "$BAD" ] || fail "jobs that did not end COMPLETED with exit code 0:0:
$BAD"
[ "$(cut -d'|' -f4,5 <<<"$LINES" | sort -u)" = "$PARTITION|$ACCOUNT" ] \
    || fail "jobs not all in partition $PARTITION and charged to account $ACCOUNT"

# the sweep's outputs
SUMMARY="$(ls "$W"/results/sweep/*/summary.csv)"
[ "$(wc -l <"$SUMMARY")" = 3 ] || fail "$SUMMARY does not have a header and 2 rows"
for f in summary.png summary.pdf summary_plot.csv sweep.json; do
    [ -s "$(dirname "$SUMMARY")/$f" ] || fail "missing $(dirname "$SUMMARY")/$f"
done
say "summary table $SUMMARY:"
cat "$SUMMARY"
# resources from the benchmark files: the jobs of a next sweep ask for what this one measured
cat >"$W/configs/slurm_test_sweep2.yaml" <<'EOF'
sweep:
  grid:
    pen.radius: [0.0045, 0.005]
    friction.mu: [0.8]
EOF
read -r WANT_MEM WANT_RT RSS WALL < <("$BIN/python" -c 'from rich_ocp.core import resources as R
s = R.read_benchmarks(R.benchmark_files("results", "grasp"))
print(R.mem_mb(s), R.runtime_min(s), round(s.max_rss_mb), round(s.wall_s, 1))')
"$BIN/snakemake" -n sweep --workflow-profile profiles/slurm \
    --configfile configs/quick.yaml configs/slurm_test_sweep2.yaml >"$D/log/snakemake-next.log" 2>&1 \
    || { tail -30 "$D/log/snakemake-next.log"; fail "dry run of a next sweep failed"; }
NEXT="$(awk '/^rule sweep_grasp:/ {on = 1} on && /resources:/ {print; on = 0}' "$D/log/snakemake-next.log")"
[ -n "$NEXT" ] || fail "no sweep_grasp jobs in the dry run of a next sweep"
say "the grasp jobs measured max_rss $RSS MB, $WALL s: a next sweep's grasp jobs ask for mem_mb=$WANT_MEM, runtime=$WANT_RT:"
echo "$NEXT"
if grep -vqE "mem_mb=$WANT_MEM, .*runtime=$WANT_RT\b" <<<"$NEXT"; then
    fail "the next sweep's grasp jobs do not ask for mem_mb=$WANT_MEM, runtime=$WANT_RT"
fi

say "OK: $N_EXPECTED SLURM jobs ($(tr '\n' ' ' <<<"$EXPECTED")) COMPLETED in $(( $(date +%s) - T0 )) s"
