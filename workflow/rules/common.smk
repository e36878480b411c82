# Helpers shared by the rule files.

import json
import os

from rich_ocp.cli import stage_blocks
from rich_ocp.config import select_blocks

RESULTS = "results"


def stage_config(stage):
    """JSON of the config blocks `stage` reads (declared in rich_ocp/cli.py), for params.

    Pass it to the CLI as `--config-json {params.cfg:q}`. Being a param, it makes Snakemake
    rerun the job, and every job downstream, when one of these blocks changes.
    """
    return json.dumps(select_blocks(CFG, stage_blocks(stage)), sort_keys=True)


def logfile(name):
    return f"{RESULTS}/logs/{name}.log"


def benchfile(name):
    return f"{RESULTS}/benchmarks/{name}.tsv"
