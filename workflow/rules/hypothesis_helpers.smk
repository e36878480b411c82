# Helpers of hypothesis.smk (functions apart from rules, for Snakemake's lint).

HYPOTHESIS_PATH = config["hypothesis"]["path"]


def hypothesis_config(wildcards):
    return paths_config("hypothesis", HYPOTHESIS_PATH)
