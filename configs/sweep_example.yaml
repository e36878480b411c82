# Example parameter sweep (docs/sweep.md): 3 x 2 x 3 = 18 grid points, one grasp-quality job each;
# the pen radii other than the base 0.005 m get a workspace job each, the friction values
# reuse the base workspace. Run it (after the targets, as always with --configfile):
#   uv run snakemake sweep --configfile configs/sweep_example.yaml                     # locally
#   uv run snakemake sweep --configfile configs/quick.yaml configs/sweep_example.yaml  # quick sizes
#   uv run snakemake sweep --workflow-profile profiles/slurm --configfile configs/sweep_example.yaml
# Results: results/sweep/<hash>/summary.csv, summary.png (docs/sweep.md).
sweep:
  grid:
    friction.mu: [0.5, 1.0, 1.5]
    friction.c_max: [5, 10]
    pen.radius: [0.004, 0.005, 0.006]
