# Helpers of workflow/rules/grasp_task.smk (functions apart from rules, for Snakemake's lint).
# The study's points are fixed by the config (rich_ocp/study/grasp_task.py point_ids): top01.. (the
# holdable grasps of largest Q_g) and rnd01.. (random holdable ones); which sample each point
# is, the select job decides from the grasp stage's results.

from rich_ocp.study import grasp_task as _grasp_task

GRASP_TASK_POINTS = _grasp_task.point_ids(CFG.grasp_task.k_top, CFG.grasp_task.k_random)
GRASP_TASK_PATHS = list(CFG.grasp_task.paths)
GRASP_TASK_DIR = f"{RESULTS}/grasp_task"


def grasp_task_point_config(wildcards):
    """The grasp-task stage's blocks with `paths` cut down to the study's paths."""
    return paths_config("grasp-task", GRASP_TASK_PATHS)


def grasp_task_point_inputs(wildcards):
    inputs = {
        "hand": config["hand"]["description"],
        "registration": rules.workspace.output.registration,
        "grasp": f"{GRASP_TASK_DIR}/grasps/{wildcards.point}.json",
    }
    for name in GRASP_TASK_PATHS:
        if name in SIM_PATHS:
            entry = _sim_path_entry(name)
            if entry.get("kind") == "svg" and entry.get("file"):
                inputs[f"svg_{name}"] = entry["file"]
    return inputs


# the study's figure and table, when every path it writes is configured (a paths: list of
# your own without them drops the study from the default targets)
GRASP_TASK_TARGETS = (
    [f"{GRASP_TASK_DIR}/table.csv", f"{RESULTS}/figures/fig_grasp_task.png"]
    if all(p in SIM_PATHS for p in GRASP_TASK_PATHS)
    else []
)
