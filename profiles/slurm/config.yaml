# SLURM profile (docs/slurm.md): every job is submitted with sbatch through
# snakemake-executor-plugin-slurm, e.g.
#   uv run snakemake sweep --workflow-profile profiles/slurm --configfile configs/sweep_example.yaml
# The rules size their jobs from the benchmark files of earlier runs (threads, mem_mb,
# runtime: workflow/rules/resources.smk); default-resources covers the rules that do not.
# Your cluster's account and partition: uncomment them below, or copy this directory to
# profiles/<cluster>/ and edit it there (a --default-resources on the command line replaces
# this whole block, so restate mem_mb and runtime there).
executor: slurm
jobs: 100                   # jobs queued or running at once
latency-wait: 60            # s: outputs written on a compute node may show late on the login node
retries: 1                  # a failed job is resubmitted once, with attempt 2 (twice the memory and time)
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
keep-incomplete: false
default-resources:
  mem_mb: 4096              # MB, for rules without benchmark-based resources
  runtime: 120              # min
  # slurm_account: my_account      # sbatch -A (default: the plugin guesses it with sacct, else none)
  # slurm_partition: my_partition  # sbatch -p (default: the cluster's default partition)
# set-resources:                    # per rule, e.g. a partition or extra sbatch options
#   sweep_grasp:
#     slurm_partition: short
#     slurm_extra: "'--qos=normal --constraint=intel'"
