# Writing simulation (Sec. IV): one job per (path, mode, variant), driven by the `paths:` config.
# e.g. `snakemake results/sim/hello/object_rich.csv` after adding a path named `hello`.
# Helpers (sim_config, sim_inputs, SIM_PATHS) are in sim_helpers.smk.


rule simulate:
    input:
        unpack(sim_inputs),
    output:
        csv=f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
        summary=f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}_summary.json",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
        mode="|".join(SIM_MODES),
        variant="|".join(SIM_VARIANTS),
    params:
        cfg=sim_config,
        out=lambda wildcards, output: os.path.dirname(output.csv),
    log:
        f"{RESULTS}/logs/sim/{{path}}_{{mode}}_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sim/{{path}}_{{mode}}_{{variant}}.tsv"
    shell:
        "rich-ocp simulate --path {wildcards.path} --mode {wildcards.mode} --variant {wildcards.variant}"
        " --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


SIM_TARGETS = expand(
    f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
    path=SIM_PATHS,
    mode=config["sim"]["modes"],
    variant=config["sim"]["variants"],
)
