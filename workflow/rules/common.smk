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


def paths_config(stage, names):
    """`stage_config(stage)` with `paths` cut down to the entries named `names` (one name or
    a list), in the config's order: editing another path reruns none of the stage's jobs."""
    names = [names] if isinstance(names, str) else list(names)
    data = json.loads(stage_config(stage))
    data["paths"] = [p for p in data["paths"] if p["name"] in names]
    return json.dumps(data, sort_keys=True)


def logfile(name):
    return f"{RESULTS}/logs/{name}.log"


def benchfile(name):
    return f"{RESULTS}/benchmarks/{name}.tsv"
