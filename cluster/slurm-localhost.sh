#!/bin/bash
# Proves docs/cluster.md's scripts on a one-node Slurm: installs Debian's slurm-wlm and munge,
# starts munged, slurmctld and slurmd on this machine, runs the demo night unsharded, submits it
# with submit.sh as a 3-task array plus the dependent merge, and compares the merged products
# with the unsharded run's, file by file. Run by hand as root (not in CI):
#   cluster/slurm-localhost.sh [WORKDIR]
set -euo pipefail
repo=$(realpath "$(dirname "$0")/..")
work=$(realpath -m "${1:-/tmp/astroplate-slurm}")
rm -rf "$work"
mkdir -p "$work"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ { print int($2 / 1024) - 512 }' /proc/meminfo)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
# No cgroups here (a container or a plain VM): processes tracked through /proc, no task plugin.
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=astroplate-test
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
[ -s /etc/munge/munge.key ] || mungekey --create
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
pkill -x slurmd || true
pkill -x slurmctld || true
pgrep -x munged >/dev/null || runuser -u munge -- munged
slurmctld -i
slurmd
for _ in $(seq 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed)' && break
    sleep 1
done
sinfo

cd "$repo"
cargo build --release -q
export ASTROPLATE=$repo/target/release/astroplate
# By its absolute path, as submit.sh names it to the tasks: the report names the pipeline file.
$ASTROPLATE run "$repo/pipelines/demo.toml" --out "$work/whole" --threads 2 2>/dev/null
merge_job=$(cluster/submit.sh pipelines/demo.toml 3 "$work/array" --cpus-per-task=1 --mem=1G)
echo "merge job $merge_job submitted after the array"
while squeue -h | grep -q .; do
    squeue -h -o '%i %j %T %R'
    sleep 2
done
# Every product as the unsharded run wrote it; run.log but for the folder's name and the merge line.
status=0
cd "$work"
for f in $(cd whole && find . -type f | sort); do
    if [ "$f" = ./run.log ]; then
        diff <(sed "s#$work/whole#OUT#g" whole/run.log) \
            <(sed "s#$work/array/night#OUT#g" array/night/run.log | grep -v '^merge: ') \
            || status=1
    else
        cmp "whole/$f" "array/night/$f" || status=1
    fi
done
extra=$(comm -13 <(cd whole && find . -type f | sort) <(cd array/night && find . -type f | sort))
[ -z "$extra" ] || { echo "only in the merged run: $extra"; status=1; }
n=$(cd whole && find . -type f | wc -l)
if [ $status = 0 ]; then
    echo "OK: the array job's merged products are the unsharded run's ($n files identical)"
else
    echo "FAILED: the merged products differ"
fi
scontrol shutdown >/dev/null 2>&1 || true  # the daemons stop; munged stays
exit $status
