# The hypothesis under disturbance (beyond the paper; rich_ocp/study/disturbance.py): force pulses
# on the writing pen, with and without RICH, in object and hand mode;
# `snakemake results/figures/fig_disturbance.png`.
# Helpers (disturbance_config, path_inputs) are in claims_helpers.smk.


rule disturbance:
    input:
        unpack(lambda wildcards: path_inputs(DISTURBANCE_PATH)),
    output:
        table=f"{RESULTS}/disturbance/{DISTURBANCE_PATH}/table.csv",
        trials=f"{RESULTS}/disturbance/{DISTURBANCE_PATH}/trials.csv",
        summary=f"{RESULTS}/disturbance/{DISTURBANCE_PATH}/summary.json",
    params:
        cfg=disturbance_config,
        out=lambda wildcards, output: os.path.dirname(output.table),
    log:
        logfile("disturbance"),
    benchmark:
        benchfile("disturbance")
    shell:
        "rich-ocp disturbance --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig_disturbance:
    input:
        table=rules.disturbance.output.table,
        trials=rules.disturbance.output.trials,
    output:
        png=report(
            f"{RESULTS}/figures/fig_disturbance.png",
            caption="../report/fig_disturbance.rst",
            category="Figures",
            labels={"figure": "disturbance"},
        ),
        pdf=f"{RESULTS}/figures/fig_disturbance.pdf",
        csv=f"{RESULTS}/figures/fig_disturbance.csv",
    params:
        cfg=stage_config("fig_disturbance"),
        dist=lambda wildcards, input: os.path.dirname(input.table),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_disturbance"),
    benchmark:
        benchfile("fig_disturbance")
    shell:
        "rich-ocp figure fig_disturbance --disturbance {params.dist} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"
