# Receding-horizon re-planning of the OCP in MuJoCo hand mode (rich_ocp/ocp/mpc.py, mpc_stage.py):
# `snakemake results/mpc/<path>/summary.json`; `rule all` runs it on the triangle (MPC_PATHS).


rule mpc:
    input:
        unpack(mpc_inputs),
    output:
        log=f"{RESULTS}/mpc/{{path}}/log.csv",
        solves=f"{RESULTS}/mpc/{{path}}/solves.csv",
        summary=f"{RESULTS}/mpc/{{path}}/summary.json",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
    params:
        cfg=mpc_config,
        sim=lambda wildcards, input: os.path.dirname(input.hand_rich),
        out=lambda wildcards, output: os.path.dirname(output.summary),
    log:
        f"{RESULTS}/logs/mpc/{{path}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/mpc/{{path}}.tsv"
    # the solves' wall times are measured against the period: the rule takes two cores (the
    # solver itself is single-threaded; Snakemake gives at most --cores), so on a two-core
    # machine no other job shares them, and it runs as soon as it can, before the long
    # robustness stage
    threads: 2
    priority: 10
    shell:
        "rich-ocp mpc --path {wildcards.path} --registration {input.registration} --grasp {input.grasp}"
        " --sim {params.sim} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


MPC_PATHS = [p for p in ("triangle",) if p in SIM_PATHS]
MPC_TARGETS = [f"{RESULTS}/mpc/{p}/summary.json" for p in MPC_PATHS]
