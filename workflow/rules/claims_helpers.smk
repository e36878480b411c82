# Helpers of disturbance.smk and claims.smk (functions apart from rules, for Snakemake's lint).

DISTURBANCE_PATH = config["disturbance"]["path"]
CLAIMS_PATH = config["claims"]["path"]
# the claims stage reads the runs of the paper's figures: these paths, both modes, both variants
CLAIMS_SIM_PATHS = [p for p in ("triangle", "logo") if p in SIM_PATHS]


def disturbance_config(wildcards):
    return paths_config("disturbance", DISTURBANCE_PATH)


def claims_sensitivity_config(wildcards):
    return paths_config("claims-sensitivity", CLAIMS_PATH)


def path_inputs(name):
    """The hand, registration and grasp summary, and the SVG of path `name` if it has one."""
    inputs = {
        "hand": config["hand"]["description"],
        "registration": rules.workspace.output.registration,
        "grasp": rules.grasp.output.summary,
    }
    if name not in SIM_PATHS:  # the rule is not a target then; asked for, its stage names the error
        return inputs
    entry = _sim_path_entry(name)
    if entry.get("kind") == "svg" and entry.get("file"):
        inputs["svg"] = entry["file"]
    return inputs


def claims_inputs(wildcards):
    inputs = {
        "grasp": rules.grasp.output.summary,
        "runs": expand(
            f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
            path=CLAIMS_SIM_PATHS,
            mode=FIG_MODES,
            variant=SIM_VARIANTS,
        ),
        "sensitivity": rules.claims_sensitivity.output.csv,
    }
    if DISTURBANCE_PATH in SIM_PATHS:
        inputs["disturbance"] = rules.disturbance.output.table
        inputs["robustness"] = f"{RESULTS}/robustness/{DISTURBANCE_PATH}/summary.json"
    if "triangle" in SIM_PATHS:
        inputs["ocp"] = f"{RESULTS}/ocp/triangle/comparison.csv"
    inputs["hypothesis"] = f"{RESULTS}/hypothesis/{config['hypothesis']['path']}/table.csv"   # the Fig. 2 row
    if GRASP_TASK_TARGETS:
        inputs["grasp_task"] = rules.grasp_task_summary.output.summary
    return inputs


def claims_args(wildcards, input):
    args = " ".join(f"--sim {RESULTS}/sim/{p}" for p in CLAIMS_SIM_PATHS)
    args += f" --modes {','.join(FIG_MODES)} --grasp {os.path.dirname(input.grasp)}"
    args += f" --sensitivity {os.path.dirname(input.sensitivity)}"
    if "disturbance" in input.keys():
        args += f" --disturbance {os.path.dirname(input.disturbance)}"
    if "ocp" in input.keys():
        args += f" --ocp {os.path.dirname(input.ocp)}"
    args += f" --hypothesis {os.path.dirname(input.hypothesis)}"
    if "grasp_task" in input.keys():
        args += f" --grasp-task {os.path.dirname(input.grasp_task)}"
    if "robustness" in input.keys():
        args += f" --robustness {os.path.dirname(input.robustness)}"
    return args
