# Writing simulation (issue 4): one job per (path, mode, variant), driven by the `paths:` config.
# e.g. `snakemake results/sim/hello/object_rich.csv` after adding a path named `hello`.

import json
from pathlib import Path

SIM_PATHS = [p["name"] for p in config.get("paths", [])]
SIM_MODES = ["object", "hand"]
SIM_VARIANTS = ["rich", "norich"]


def _sim_path_entry(name):
    for p in config.get("paths", []):
        if p["name"] == name:
            return p
    raise WorkflowError(f"path {name!r} is not in the config's paths: {', '.join(SIM_PATHS)}")


def sim_config(wildcards):
    """The simulate stage's blocks with `paths` cut down to this job's path, so that editing
    one path reruns only its simulations."""
    data = json.loads(stage_config("simulate"))
    data["paths"] = [p for p in data["paths"] if p["name"] == wildcards.path]
    return json.dumps(data, sort_keys=True)


def sim_inputs(wildcards):
    inputs = {
        "hand": config["hand"]["description"],
        "registration": rules.workspace.output.registration,
        "grasp": rules.grasp.output.summary,
    }
    entry = _sim_path_entry(wildcards.path)
    if entry.get("kind") == "svg" and entry.get("file"):
        inputs["svg"] = entry["file"]
    return inputs


rule simulate:
    input:
        unpack(sim_inputs),
    output:
        csv=f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
        summary=f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}_summary.json",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
        mode="|".join(SIM_MODES),
        variant="|".join(SIM_VARIANTS),
    params:
        cfg=sim_config,
        out=lambda wildcards, output: os.path.dirname(output.csv),
    log:
        f"{RESULTS}/logs/sim/{{path}}_{{mode}}_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sim/{{path}}_{{mode}}_{{variant}}.tsv"
    shell:
        "rich-ocp simulate --path {wildcards.path} --mode {wildcards.mode} --variant {wildcards.variant}"
        " --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


SIM_TARGETS = expand(
    f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
    path=SIM_PATHS,
    mode=config["sim"]["modes"],
    variant=config["sim"]["variants"],
)
