# Grasp-quality search (Sec. III-B) and Fig. 5.


rule grasp:
    input:
        hand=config["hand"]["description"],
        registration=rules.workspace.output.registration,
    output:
        samples=f"{RESULTS}/grasp/samples.csv",
        candidates=f"{RESULTS}/grasp/candidates.csv",
        summary=f"{RESULTS}/grasp/summary.json",
    params:
        cfg=stage_config("grasp"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        out=lambda wildcards, output: os.path.dirname(output.samples),
    threads: lambda wildcards: int(CFG.grasp.processes)
    log:
        logfile("grasp"),
    benchmark:
        benchfile("grasp")
    shell:
        "rich-ocp grasp --workspace {params.workspace} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"


rule fig5:
    input:
        hand=config["hand"]["description"],
        registration=rules.workspace.output.registration,
        samples=rules.grasp.output.samples,
        candidates=rules.grasp.output.candidates,
        summary=rules.grasp.output.summary,
    output:
        png=report(
            f"{RESULTS}/figures/fig5.png",
            caption="../report/fig5.rst",
            category="Figures",
            labels={"figure": "fig5"},
        ),
        pdf=f"{RESULTS}/figures/fig5.pdf",
        csv=f"{RESULTS}/figures/fig5.csv",
        optimum=f"{RESULTS}/figures/fig5_optimum.csv",
    params:
        cfg=stage_config("fig5"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        grasp=lambda wildcards, input: os.path.dirname(input.samples),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig5"),
    benchmark:
        benchfile("fig5")
    shell:
        "rich-ocp figure fig5 --workspace {params.workspace} --grasp {params.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"
