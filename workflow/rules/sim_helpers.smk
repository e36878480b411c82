# Helpers of workflow/rules/sim.smk (kept apart: Snakemake's lint wants functions and rules in
# different files).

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
    return paths_config("simulate", wildcards.path)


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


def ocp_config(wildcards):
    """The ocp stage's blocks with `paths` cut down to this job's path."""
    return paths_config("ocp", wildcards.path)


def ocp_inputs(wildcards):
    """The ocp rule's inputs: the stage inputs of the path (its SVG file, if any) and the path's
    LP runs (the initial guess, and comparison.csv's rows in object and hand mode)."""
    inputs = sim_inputs(wildcards)
    for mode in ("object", "hand"):
        for variant in ("rich", "norich"):
            inputs[f"{'lp' if mode == 'object' else 'hand'}_{variant}"] = f"{RESULTS}/sim/{wildcards.path}/{mode}_{variant}.csv"
    return inputs


def mpc_config(wildcards):
    """The mpc stage's blocks with `paths` cut down to this job's path."""
    return paths_config("mpc", wildcards.path)


def mpc_inputs(wildcards):
    """The mpc rule's inputs: the stage inputs of the path and its hand-mode RICH LP run (the
    effort the summary compares with)."""
    inputs = sim_inputs(wildcards)
    inputs["hand_rich"] = f"{RESULTS}/sim/{wildcards.path}/hand_rich.csv"
    return inputs


# every configured path: its OCP and its figure
OCP_TARGETS = [f for p in SIM_PATHS for f in (f"{RESULTS}/ocp/{p}/summary.json", f"{RESULTS}/figures/fig_ocp_{p}.png")]
