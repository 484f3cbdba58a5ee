# python -m bookrl.jobs: the commands of a job list (tools/plan_jobs.py writes one), one Hydra job each.
#   python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml hydra.launcher.n_jobs=2     every job, in order, two at a time
#   python -m bookrl.jobs plan=OUT/jobs/jobs.yaml job=NAME                        one job, here
# The launcher is joblib's (local processes); any other Hydra launcher runs the same jobs (hydra/launcher=...,
# docs/evaluation.md: protocols on a cluster).
defaults:
  - override hydra/launcher: joblib
  - override hydra/job_logging: none
  - _self_

plan: ???   # the job list file: out, cwd, jobs [{name, module, args}] (bookrl/joblist.py)
job: ???    # the job to run; in a multirun (-m) every job of the list, in its order, unless given (job=a,b)

hydra:
  output_subdir: null   # the commands keep their own records in OUT/NAME/.hydra
  job:
    chdir: false
  run:
    dir: ${jobs.dir:${plan}}
  sweep:
    dir: ${jobs.dir:${plan}}   # Hydra's multirun.yaml, beside the list
    subdir: .
  sweeper:
    params:
      job: ${jobs.names:${plan}}
  help:
    template: |-
      python -m bookrl.jobs: the commands of a job list, one Hydra job each (tools/plan_jobs.py writes a list).

        python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml hydra.launcher.n_jobs=2    every job, in order, two at a time
        python -m bookrl.jobs -m plan=OUT/jobs/jobs.yaml job=NAME,NAME              some of them
        python -m bookrl.jobs plan=OUT/jobs/jobs.yaml job=NAME                      one, in this process
        python -m bookrl.jobs -m plan=... hydra/launcher=submitit_slurm ...         through another Hydra launcher

      Each job's log is OUT/NAME.log; the first failure stops the others and ends the run with one line, exit 1.
  callbacks:
    failures:
      _target_: bookrl.jobrunner.Failures
