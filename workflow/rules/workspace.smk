# Common-workspace search (Sec. III-A) and Fig. 4. The hand model: hand.smk.


rule workspace:
    input:
        hand=config["hand"]["description"],
    output:
        samples=f"{RESULTS}/workspace/samples.csv",
        cells=f"{RESULTS}/workspace/common_cells.csv",
        registration=f"{RESULTS}/workspace/registration.json",
    params:
        cfg=stage_config("workspace"),
        out=lambda wildcards, output: os.path.dirname(output.samples),
    resources:
        **bench_resources("workspace"),  # for cluster executors (profiles/slurm)
    log:
        logfile("workspace"),
    benchmark:
        benchfile("workspace")
    shell:
        "rich-ocp workspace --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig4:
    input:
        rules.workspace.output,
    output:
        png=report(
            f"{RESULTS}/figures/fig4.png",
            caption="../report/fig4.rst",
            category="Figures",
            labels={"figure": "fig4"},
        ),
        pdf=f"{RESULTS}/figures/fig4.pdf",
        csv=f"{RESULTS}/figures/fig4.csv",
    params:
        cfg=stage_config("fig4"),
        workspace=lambda wildcards, input: os.path.dirname(input[0]),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig4"),
    benchmark:
        benchfile("fig4")
    shell:
        "rich-ocp figure fig4 --workspace {params.workspace} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"

