"""Run the jobs of a job list, one Hydra job each, through a Hydra launcher: joblib's here, a cluster's there.

    python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml hydra.launcher.n_jobs=2    # every job, in order, two at a time
    python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml job=books_nominal,paired   # some of them
    python -m bookrl.jobs plan=OUT/jobs/jobs.yaml job=paired                    # one, in this process
    python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml hydra/launcher=submitit_slurm hydra.launcher.partition=P

A job list (tools/plan_jobs.py writes the results scripts' ones) names each job's command, `python -m MODULE ARGS`;
each job runs it with its log in OUT/NAME.log and prints `NAME: WALL s  LAST` (its last stdout line). The first
failure stops the others and ends the run with one line naming the job and its log, exit code 1; a bad list or job
name is one line, exit code 2. bookrl.jobrunner does the work; the config is conf/jobs.yaml.
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from bookrl.jobrunner import run_job


@hydra.main(config_path="../conf", config_name="jobs", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run_job(cfg)


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        print("interrupted: the running jobs were stopped", file=sys.stderr)
        sys.exit(130)
