# rich_ocp workflow: `uv run snakemake` reproduces everything into results/.
# Config: configs/config.yaml (defaults), overridden by --configfile / --config; validated
# against configs/schema.json (generated from rich_ocp/config/), then by the dataclasses.
# Each rule calls the `rich-ocp` CLI with only the config blocks its stage reads, so that
# Snakemake's params rerun trigger reruns exactly the stages whose config changed.

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from rich_ocp.config import ConfigError, coerce_scalars, from_dict


configfile: "configs/config.yaml"


report: "workflow/report/workflow.rst"  # `snakemake --report results/report.html`


# Snakemake passes nested --config values as strings: parse numbers/booleans first.
_coerced = coerce_scalars(dict(config))
config.clear()
config.update(_coerced)
try:
    CFG = from_dict(config)  # the CLI's checks, with a one-line message
except ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None
validate(config, "configs/schema.json", set_default=True)  # also fills in the defaults


include: "workflow/rules/common.smk"
include: "workflow/rules/resources.smk"
include: "workflow/rules/workspace.smk"
include: "workflow/rules/hand.smk"
include: "workflow/rules/grasp.smk"
include: "workflow/rules/sim_helpers.smk"
include: "workflow/rules/sim.smk"
include: "workflow/rules/ocp.smk"
include: "workflow/rules/ocp_margin.smk"
include: "workflow/rules/mpc.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/grasp_task_helpers.smk"
include: "workflow/rules/grasp_task.smk"
include: "workflow/rules/claims_helpers.smk"
include: "workflow/rules/disturbance.smk"
include: "workflow/rules/robustness.smk"
include: "workflow/rules/hypothesis_helpers.smk"
include: "workflow/rules/hypothesis.smk"
include: "workflow/rules/claims.smk"
include: "workflow/rules/sweep_helpers.smk"
include: "workflow/rules/sweep.smk"


rule all:
    default_target: True
    input:
        rules.workspace.output,
        rules.fig4.output,
        rules.hand_model.output,
        rules.grasp.output,
        rules.fig5.output,
        SIM_TARGETS,
        FIG_TARGETS,
        OCP_TARGETS,
        GRASP_TASK_TARGETS,
        CLAIMS_TARGETS,
        HYPOTHESIS_TARGETS,
        MPC_TARGETS,
        ROBUSTNESS_TARGETS,
