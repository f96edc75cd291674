#!/usr/bin/env bash
# workflow.sh -- the tiny configuration through a real (single-node, loopback) SLURM cluster
# with the project's workflow profile, then the same output checks as the local run
# (tests/test_workflow.py, pointed at this run's folder by FDEM_WORKFLOW_DIR).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
base=$(mktemp -d /tmp/fdem-slurm-ci.XXXXXX)
chmod 755 "$base"   # mariadbd runs as mysql and must reach its data folder inside
cluster="$base/cluster"
work="$base/work"
trap 'bash .ci/slurm/stop.sh "$cluster"' EXIT
bash .ci/slurm/start.sh "$cluster"
.venv/bin/pip install -q -e '.[slurm]'
mkdir -p "$work"
# A broken job-status path hangs the executor silently (see the notes): bound the run.
timeout -k 30 2400 .venv/bin/python -m snakemake -s Snakefile --directory "$work" \
    --workflow-profile config/profiles/slurm --configfile config/tiny.yaml --jobs 4
squeue -h | grep . && { echo "jobs still queued" >&2; exit 1; } || true
# Every job of the tiny workflow but `all` (assemble, compact, pair, 4 x biaxial, combine,
# figures, report, vtk) went through SLURM and completed there.
sacct -n -X -o JobID,State | tee "$base/sacct.txt"
completed=$(grep -c COMPLETED "$base/sacct.txt" || true)
if [ "$completed" -lt 11 ] || grep -vq COMPLETED "$base/sacct.txt"; then
  echo "expected 11 completed SLURM jobs, sacct says:" >&2; cat "$base/sacct.txt" >&2; exit 1
fi
checks="tiny_workflow_dataset or tiny_workflow_summary or rerun_after_success"
checks="$checks or tiny_workflow_report or exports_every_snapshot"
FDEM_WORKFLOW_DIR="$work" .venv/bin/python -m pytest -q tests/test_workflow.py -k "$checks"
echo "SLURM workflow: ok"
