# Quick sizes: the whole workflow in minutes (tests and CI use these).
# Merged over configs/config.yaml: `snakemake --configfile configs/quick.yaml`,
# `rich-ocp <stage> --config configs/config.yaml --config configs/quick.yaml`.

workspace:
  step_deg: 20.0        # deg: coarser joint sampling
  cell_mm: 8.0          # mm: coarser cells
