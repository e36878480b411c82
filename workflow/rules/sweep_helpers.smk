# Helpers of workflow/rules/sweep.smk (functions and rules in different files, for the lint).
# The sweep is expanded and its keys and values checked here, before any job runs
# (rich_ocp/study/sweep.py), whatever the target.

from rich_ocp.study import sweep as _sweep

SWEEP_STAGE_BLOCKS = {st: stage_blocks(st) for st in _sweep.ALL_SWEPT_STAGES}
try:
    SWEEP = _sweep.plan(CFG, SWEEP_STAGE_BLOCKS)  # None when sweep.grid is empty
except ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None
SWEEP_HASH = SWEEP.hash if SWEEP else "NO_SWEEP"
SWEEP_POINTS = [p.id for p in SWEEP.points] if SWEEP else []
SWEEP_WORKSPACES = list(SWEEP.workspaces) if SWEEP else []
SWEEP_DIR = f"{RESULTS}/sweep/{SWEEP_HASH}"


def _sweep_point(wildcards):
    try:
        return SWEEP.point(wildcards.point)
    except (AttributeError, KeyError):
        raise WorkflowError(f"sweep point {wildcards.point!r} is not a point of the configured sweep") from None


def _sweep_registration(point):
    if point.workspace is None:
        return rules.workspace.output.registration  # the base workspace (results/workspace)
    return f"{SWEEP_DIR}/workspace/{point.workspace}/registration.json"


def sweep_workspace_config(wildcards):
    cfg = SWEEP.workspaces[wildcards.ws]
    return json.dumps(_sweep.stage_data(cfg, SWEEP_STAGE_BLOCKS["workspace"]), sort_keys=True)


def sweep_workspace_inputs(wildcards):
    return {"hand": str(SWEEP.workspaces[wildcards.ws].hand.description)}


def sweep_point_config(stage):
    """params function: the blocks `stage` reads, with the point's values."""
    return lambda wildcards: _sweep.point_json(_sweep_point(wildcards), stage, SWEEP)


def sweep_point_inputs(wildcards):
    p = _sweep_point(wildcards)
    return {"hand": str(p.cfg.hand.description), "registration": _sweep_registration(p)}


def sweep_sim_inputs(wildcards):
    return {
        **sweep_point_inputs(wildcards),
        "grasp": f"{SWEEP_DIR}/points/{wildcards.point}/grasp/summary.json",
    }


def sweep_grasp_threads(wildcards):
    return int(_sweep_point(wildcards).cfg.grasp.processes)


def sweep_summary_inputs(wildcards):
    if SWEEP is None:
        raise WorkflowError(
            "no sweep configured: set sweep.grid in a config file (e.g. configs/sweep_example.yaml), "
            "then `snakemake sweep --configfile configs/sweep_example.yaml`"
        )
    inputs = {"grasp": expand(f"{SWEEP_DIR}/points/{{point}}/grasp/summary.json", point=SWEEP_POINTS)}
    if SWEEP.spec["simulate"]:
        inputs["sim"] = expand(
            f"{SWEEP_DIR}/points/{{point}}/sim/{SWEEP.spec['mode']}_{{variant}}_summary.json",
            point=SWEEP_POINTS,
            variant=_sweep.SIM_VARIANTS,
        )
    return inputs


def sweep_targets(wildcards):
    sweep_summary_inputs(wildcards)  # the error when no sweep is configured
    return [f"{SWEEP_DIR}/summary.csv", f"{SWEEP_DIR}/summary.png"]
