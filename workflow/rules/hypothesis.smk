# The hypothesis as the paper states it (Sec. I, Fig. 2): the minimal MuJoCo model and the
# writing hand with frozen fingertip forces, with and without the palm contact;
# `snakemake results/figures/fig2.png`. Helpers (hypothesis_config) are in hypothesis_helpers.smk,
# path_inputs in claims_helpers.smk.


rule hypothesis:
    input:
        unpack(lambda wildcards: path_inputs(HYPOTHESIS_PATH)),
    output:
        table=report(
            f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/table.csv",
            caption="../report/hypothesis.rst",
            category="Claims",
            labels={"table": "Fig. 2 in the writing hand"},
        ),
        trials=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/trials.csv",
        sweep=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/sweep.csv",
        undisturbed=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/undisturbed.csv",
        minimal_ramp=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/minimal_ramp.csv",
        minimal_pulses=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/minimal_pulses.csv",
        minimal_table=report(
            f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/minimal_table.csv",
            caption="../report/minimal_fig2.rst",
            category="Claims",
            labels={"table": "Fig. 2, minimal model"},
        ),
        minimal_cones=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/minimal_cones.csv",
        summary=f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/summary.json",
    params:
        cfg=hypothesis_config,
        out=lambda wildcards, output: os.path.dirname(output.table),
    log:
        logfile("hypothesis"),
    benchmark:
        benchfile("hypothesis")
    shell:
        "rich-ocp hypothesis --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig2:
    input:
        table=rules.hypothesis.output.table,
        sweep=rules.hypothesis.output.sweep,
        minimal_ramp=rules.hypothesis.output.minimal_ramp,
        minimal_pulses=rules.hypothesis.output.minimal_pulses,
        minimal_table=rules.hypothesis.output.minimal_table,
        summary=rules.hypothesis.output.summary,
    output:
        png=report(
            f"{RESULTS}/figures/fig2.png",
            caption="../report/fig2.rst",
            category="Figures",
            labels={"figure": "fig2"},
        ),
        pdf=f"{RESULTS}/figures/fig2.pdf",
        csv=f"{RESULTS}/figures/fig2.csv",
    params:
        cfg=stage_config("fig2"),
        hyp=lambda wildcards, input: os.path.dirname(input.table),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig2"),
    benchmark:
        benchfile("fig2")
    shell:
        "rich-ocp figure fig2 --hypothesis {params.hyp} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"


HYPOTHESIS_TARGETS = (
    [f"{RESULTS}/figures/fig2.png", f"{RESULTS}/hypothesis/{HYPOTHESIS_PATH}/table.csv"]
    if HYPOTHESIS_PATH in SIM_PATHS
    else []
)
