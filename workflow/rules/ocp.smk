# Trajectory optimisation (issue 5): one job per path, `snakemake results/ocp/<path>/summary.json`.
# Helpers (ocp_config, OCP_TARGETS) are in sim_helpers.smk.


rule ocp:
    input:
        hand=config["hand"]["description"],
        registration=rules.workspace.output.registration,
        grasp=rules.grasp.output.summary,
        lp_rich=f"{RESULTS}/sim/{{path}}/object_rich.csv",  # comparison.csv and ocp.guess: lp_run
        lp_norich=f"{RESULTS}/sim/{{path}}/object_norich.csv",
    output:
        solution=f"{RESULTS}/ocp/{{path}}/solution.csv",
        summary=f"{RESULTS}/ocp/{{path}}/summary.json",
        comparison=f"{RESULTS}/ocp/{{path}}/comparison.csv",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
    params:
        cfg=ocp_config,
        sim=lambda wildcards, input: os.path.dirname(input.lp_rich),
        out=lambda wildcards, output: os.path.dirname(output.summary),
    log:
        f"{RESULTS}/logs/ocp/{{path}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/ocp/{{path}}.tsv"
    shell:
        "rich-ocp ocp --path {wildcards.path} --registration {input.registration} --grasp {input.grasp}"
        " --sim {params.sim} --guess-csv {input.lp_rich} --config-json {params.cfg:q} --out {params.out}"
        " > {log} 2>&1"


rule fig_ocp:
    input:
        registration=rules.workspace.output.registration,
        summary=f"{RESULTS}/ocp/triangle/summary.json",
        lp_rich=f"{RESULTS}/sim/triangle/hand_rich.csv",
        lp_norich=f"{RESULTS}/sim/triangle/hand_norich.csv",
    output:
        png=report(
            f"{RESULTS}/figures/fig_ocp.png",
            caption="../report/fig_ocp.rst",
            category="Figures",
            labels={"figure": "ocp"},
        ),
        pdf=f"{RESULTS}/figures/fig_ocp.pdf",
        csv=f"{RESULTS}/figures/fig_ocp.csv",
    params:
        cfg=stage_config("fig_ocp"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        ocp=lambda wildcards, input: os.path.dirname(input.summary),
        sim=lambda wildcards, input: os.path.dirname(input.lp_rich),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_ocp"),
    benchmark:
        benchfile("fig_ocp")
    shell:
        "rich-ocp figure fig_ocp --ocp {params.ocp} --sim {params.sim} --workspace {params.workspace}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"
