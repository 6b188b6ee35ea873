# Shared by scripts/cluster/*.sh: where the single-node cluster lives and how to reach it.
# Everything (Slurm's config, state and logs, PostgreSQL's data, MLflow's artifacts) is under one
# folder, so nothing system-wide is edited apart from the packages apt installs.
CLUSTER_DIR=${SHIFTNORM_CLUSTER_DIR:-/tmp/shiftnorm-cluster}
PG_PORT=${SHIFTNORM_PG_PORT:-55432}
MLFLOW_PORT=${SHIFTNORM_MLFLOW_PORT:-55000}
SLURMCTLD_PORT=${SHIFTNORM_SLURMCTLD_PORT:-56817}
SLURMD_PORT=${SHIFTNORM_SLURMD_PORT:-56818}
PG_BIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
export SLURM_CONF="$CLUSTER_DIR/slurm.conf"
MLFLOW_URI="http://127.0.0.1:$MLFLOW_PORT"
say() { echo "cluster: $*"; }

# The start time of process $1 (clock ticks after boot: field 22 of /proc/PID/stat, read after the
# command name, which may hold spaces). With the pid it names one process: a pid the kernel has since
# given to another process does not pass for the one recorded.
proc_start() {
    local stat fields
    stat=$(cat "/proc/$1/stat" 2>/dev/null) || return 1
    read -r -a fields <<< "${stat##*) }"
    echo "${fields[19]}"
}
