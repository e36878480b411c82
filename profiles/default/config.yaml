# Default workflow profile: used automatically by plain `snakemake` from the repo root.
cores: all
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
keep-incomplete: false
