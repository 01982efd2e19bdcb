#!/bin/bash
# ghostflip under Slurm. Edit the #SBATCH lines (nodes, tasks, time) and the
# three settings below, then `sbatch scripts/slurm/ghostflip.sbatch` from the
# ghostflip folder. Submitting it again goes on from the newest checkpoint in
# the output folder (--restart), on whatever task count the new job has.
#
# The time limit: Slurm sends SIGTERM to this script 120 s before it
# (--signal=B:TERM@120: "B:" signals the batch shell alone, which runs
# mpirun itself rather than srun); the script passes it to mpirun (as
# SIGUSR1, below), every rank finishes its substep, one checkpoint is
# written and ghostflip exits 4.
# With GHOSTFLIP_RESUBMIT=1 the script then submits itself again.
#SBATCH --job-name=ghostflip
#SBATCH --nodes=1
#SBATCH --ntasks=2
#SBATCH --time=01:00:00
#SBATCH --signal=B:TERM@120
#SBATCH --output=ghostflip-%j.out

# The scene, its overrides (key=value ...) and PETSc options, and the
# executable (as built by scripts/run or cmake).
SCENE=${GHOSTFLIP_SCENE:-scenes/dam_break.toml}
ARGS=${GHOSTFLIP_ARGS:-}
GHOSTFLIP=${GHOSTFLIP:-${SLURM_SUBMIT_DIR:-.}/build-release/ghostflip}
# Where the frames and checkpoints go: the scene's output.folder unless
# overridden here (a restart needs to know it).
OUT=${GHOSTFLIP_OUT:-out/$(basename "$SCENE" .toml)}

set -u
cd "${SLURM_SUBMIT_DIR:-.}"
# Open MPI takes the node list and the task count from Slurm.
if [[ $(id -u) -eq 0 ]]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
# Words split on blanks, never glob-expanded: effects=[] and
# domain.cells=[64,64,64] are glob patterns to the shell.
read -r -a args <<<"$ARGS"
read -r -a restart_args <<<"${GHOSTFLIP_RESTART_ARGS:-}"
if compgen -G "$OUT/checkpoint_*.h5" >/dev/null; then
  echo "ghostflip.sbatch: going on from the newest checkpoint in $OUT"
  # A restart takes its scene from the checkpoint; only time.end,
  # time.max_steps and output.checkpoint_* may change ($GHOSTFLIP_RESTART_ARGS).
  cmd=("$GHOSTFLIP" --restart "$OUT" "${restart_args[@]}")
else
  cmd=("$GHOSTFLIP" "$SCENE" "output.folder=$OUT" "${args[@]}")
fi
echo "ghostflip.sbatch: job ${SLURM_JOB_ID:-?} on ${SLURM_NTASKS:-?} tasks: ${cmd[*]}"
# mpirun in the background, so that the shell can take SIGTERM and pass it on.
mpirun "${cmd[@]}" &
pid=$!
stopping=0
# Passed on as SIGUSR1, which ghostflip takes as it takes SIGTERM: Open MPI's
# mpirun forwards both to the ranks, but exits 1 after a SIGTERM whatever
# they return, and with their status (4) after a SIGUSR1.
trap 'stopping=1; echo "ghostflip.sbatch: SIGTERM (time limit near): asking ghostflip for a checkpoint"; kill -USR1 $pid' TERM
wait $pid
status=$?
# A trap ends that wait early: wait again, for mpirun's own status.
if ((stopping)); then
  wait $pid
  status=$?
fi
echo "ghostflip.sbatch: ghostflip exited with $status"
if [[ $status -eq 4 && ${GHOSTFLIP_RESUBMIT:-0} == 1 ]]; then
  echo "ghostflip.sbatch: stopped with a checkpoint; submitting the job again"
  sbatch "${GHOSTFLIP_SBATCH:-$SLURM_SUBMIT_DIR/scripts/slurm/ghostflip.sbatch}"
fi
exit $status
