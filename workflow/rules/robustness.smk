# Model error (beyond the paper; rich_ocp/study/robustness.py): the hand-mode RICH LP, the OCP
# replay and the MPC writing the disturbance study's path on a plant that differs from their model,
# one case at a time. Not in `rule all`: one MPC run per case;
# `snakemake results/robustness/<path>/model_error.csv` makes it.


rule robustness:
    input:
        unpack(sim_inputs),
        lp_rich=f"{RESULTS}/sim/{{path}}/object_rich.csv",
    output:
        table=f"{RESULTS}/robustness/{{path}}/model_error.csv",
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
