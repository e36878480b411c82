# Trajectory optimisation (beyond the paper; rich_ocp/ocp/): one job per path of `paths:`, e.g.
# `snakemake results/ocp/hello/summary.json` after adding a path named `hello`.
# Helpers (ocp_inputs, ocp_config, OCP_TARGETS) are in sim_helpers.smk.


rule ocp:
    input:
        unpack(ocp_inputs),
    output:
        solution=f"{RESULTS}/ocp/{{path}}/solution.csv",
        trajectory=f"{RESULTS}/ocp/{{path}}/trajectory.csv",
        summary=f"{RESULTS}/ocp/{{path}}/summary.json",
        comparison=f"{RESULTS}/ocp/{{path}}/comparison.csv",
        replay=f"{RESULTS}/ocp/{{path}}/replay.csv",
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
        summary=f"{RESULTS}/ocp/{{path}}/summary.json",
        trajectory=f"{RESULTS}/ocp/{{path}}/trajectory.csv",
        replay=f"{RESULTS}/ocp/{{path}}/replay.csv",
        lp_rich=f"{RESULTS}/sim/{{path}}/hand_rich.csv",
        lp_norich=f"{RESULTS}/sim/{{path}}/hand_norich.csv",
    output:
        png=report(
            f"{RESULTS}/figures/fig_ocp_{{path}}.png",
            caption="../report/fig_ocp.rst",
            category="Figures",
            labels={"figure": "ocp", "path": "{path}"},
        ),
        pdf=f"{RESULTS}/figures/fig_ocp_{{path}}.pdf",
        csv=f"{RESULTS}/figures/fig_ocp_{{path}}.csv",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
    params:
        cfg=stage_config("fig_ocp"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        ocp=lambda wildcards, input: os.path.dirname(input.summary),
        sim=lambda wildcards, input: os.path.dirname(input.lp_rich),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        f"{RESULTS}/logs/fig_ocp/{{path}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/fig_ocp/{{path}}.tsv"
    shell:
        "rich-ocp figure fig_ocp --ocp {params.ocp} --sim {params.sim} --workspace {params.workspace}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"
