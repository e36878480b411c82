# Robustness (beyond the paper; rich_ocp/study/robustness.py): the hand-mode RICH LP, the OCP
# replay and the MPC writing a path on a plant that differs from their model, one case at a
# time (model_error.csv), and under the disturbance stage's pulses (pulses.csv); fig_robustness
# draws both. `rule all` makes them for the disturbance path (disturbance.path).


rule robustness:
    input:
        unpack(sim_inputs),
        lp_rich=f"{RESULTS}/sim/{{path}}/object_rich.csv",
    output:
        table=f"{RESULTS}/robustness/{{path}}/model_error.csv",
        pulses=f"{RESULTS}/robustness/{{path}}/pulses.csv",
        pulse_trials=f"{RESULTS}/robustness/{{path}}/pulse_trials.csv",
        summary=f"{RESULTS}/robustness/{{path}}/summary.json",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
    params:
        cfg=lambda wildcards: paths_config("robustness", wildcards.path),
        sim=lambda wildcards, input: os.path.dirname(input.lp_rich),
        out=lambda wildcards, output: os.path.dirname(output.table),
    log:
        f"{RESULTS}/logs/robustness/{{path}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/robustness/{{path}}.tsv"
    shell:
        "rich-ocp robustness --path {wildcards.path} --registration {input.registration} --grasp {input.grasp}"
        " --sim {params.sim} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig_robustness:
    input:
        table=f"{RESULTS}/robustness/{DISTURBANCE_PATH}/model_error.csv",
        pulses=f"{RESULTS}/robustness/{DISTURBANCE_PATH}/pulses.csv",
    output:
        png=report(
            f"{RESULTS}/figures/fig_robustness.png",
            caption="../report/fig_robustness.rst",
            category="Figures",
            labels={"figure": "robustness"},
        ),
        pdf=f"{RESULTS}/figures/fig_robustness.pdf",
        csv=f"{RESULTS}/figures/fig_robustness.csv",
    params:
        cfg=stage_config("fig_robustness"),
        study=lambda wildcards, input: os.path.dirname(input.table),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_robustness"),
    benchmark:
        benchfile("fig_robustness")
    shell:
        "rich-ocp figure fig_robustness --robustness {params.study} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"


ROBUSTNESS_TARGETS = (
    [f"{RESULTS}/robustness/{DISTURBANCE_PATH}/model_error.csv", f"{RESULTS}/figures/fig_robustness.png"]
    if DISTURBANCE_PATH in SIM_PATHS
    else []
)
