# Parameter sweeps (docs/sweep.md): `snakemake sweep --configfile configs/sweep_example.yaml`.
# The sweep: block's grid expands into points (rich_ocp/study/sweep.py); per point one grasp job
# (and, with sweep.simulate, one simulation per controller variant), per distinct set of
# workspace blocks other than the base one a workspace job; then the summary table and
# figure. Everything under results/sweep/<hash>/ (hash of the grid, the sweep's options and
# the base blocks of the swept stages). Helpers are in sweep_helpers.smk; resources (for
# profiles/slurm) come from the benchmark files (resources.smk).


localrules:
    sweep,


rule sweep:
    input:
        sweep_targets,


rule sweep_workspace:
    input:
        unpack(sweep_workspace_inputs),
    output:
        samples=f"{RESULTS}/sweep/{{sweep}}/workspace/{{ws}}/samples.csv",
        cells=f"{RESULTS}/sweep/{{sweep}}/workspace/{{ws}}/common_cells.csv",
        registration=f"{RESULTS}/sweep/{{sweep}}/workspace/{{ws}}/registration.json",
    wildcard_constraints:
        sweep=SWEEP_HASH,
        ws="|".join(SWEEP_WORKSPACES) if SWEEP_WORKSPACES else "NO_WORKSPACE",
    params:
        cfg=sweep_workspace_config,
        out=lambda wildcards, output: os.path.dirname(output.samples),
    threads: bench_threads("workspace")
    resources:
        **bench_resources("workspace"),
    log:
        f"{RESULTS}/logs/sweep/{{sweep}}/workspace_{{ws}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep/{{sweep}}/workspace_{{ws}}.tsv"
    shell:
        "rich-ocp workspace --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule sweep_grasp:
    input:
        unpack(sweep_point_inputs),
    output:
        samples=f"{RESULTS}/sweep/{{sweep}}/points/{{point}}/grasp/samples.csv",
        candidates=f"{RESULTS}/sweep/{{sweep}}/points/{{point}}/grasp/candidates.csv",
        summary=f"{RESULTS}/sweep/{{sweep}}/points/{{point}}/grasp/summary.json",
    wildcard_constraints:
        sweep=SWEEP_HASH,
        point="|".join(SWEEP_POINTS) if SWEEP_POINTS else "NO_POINTS",
    params:
        cfg=sweep_point_config("grasp"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        out=lambda wildcards, output: os.path.dirname(output.summary),
    threads: sweep_grasp_threads
    resources:
        **bench_resources("grasp"),
    log:
        f"{RESULTS}/logs/sweep/{{sweep}}/grasp_{{point}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep/{{sweep}}/grasp_{{point}}.tsv"
    shell:
        "rich-ocp grasp --workspace {params.workspace} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"


# A run that drops the pen exits 3 with its outputs written: a result of the sweep (its
# status is in the summary table), not a failed job.
rule sweep_simulate:
    input:
        unpack(sweep_sim_inputs),
    output:
        csv=f"{RESULTS}/sweep/{{sweep}}/points/{{point}}/sim/{{mode}}_{{variant}}.csv",
        summary=f"{RESULTS}/sweep/{{sweep}}/points/{{point}}/sim/{{mode}}_{{variant}}_summary.json",
    wildcard_constraints:
        sweep=SWEEP_HASH,
        point="|".join(SWEEP_POINTS) if SWEEP_POINTS else "NO_POINTS",
        mode=CFG.sweep.mode,
        variant="rich|norich",
    params:
        cfg=sweep_point_config("simulate"),
        path=CFG.sweep.path,
        out=lambda wildcards, output: os.path.dirname(output.csv),
    resources:
        **bench_resources("simulate"),
    log:
        f"{RESULTS}/logs/sweep/{{sweep}}/simulate_{{point}}_{{mode}}_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep/{{sweep}}/simulate_{{point}}_{{mode}}_{{variant}}.tsv"
    shell:
        "rc=0; MUJOCO_GL=egl rich-ocp simulate --path {params.path} --mode {wildcards.mode}"
        " --variant {wildcards.variant} --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1 || rc=$?;"
        " [ $rc -eq 0 ] || [ $rc -eq 3 ]"


rule sweep_summary:
    input:
        unpack(sweep_summary_inputs),
    output:
        csv=f"{RESULTS}/sweep/{{sweep}}/summary.csv",
        json=f"{RESULTS}/sweep/{{sweep}}/sweep.json",
        png=f"{RESULTS}/sweep/{{sweep}}/summary.png",
        pdf=f"{RESULTS}/sweep/{{sweep}}/summary.pdf",
        plot=f"{RESULTS}/sweep/{{sweep}}/summary_plot.csv",
    wildcard_constraints:
        sweep=SWEEP_HASH,
    params:
        cfg=_sweep.stage_json(CFG, stage_blocks("sweep-summary")),  # keeps the grid's order
        points=lambda wildcards, output: os.path.join(os.path.dirname(output.csv), "points"),
        out=lambda wildcards, output: os.path.dirname(output.csv),
    resources:
        **bench_resources("sweep_summary"),
    log:
        f"{RESULTS}/logs/sweep/{{sweep}}/sweep_summary.log",
    benchmark:
        f"{RESULTS}/benchmarks/sweep/{{sweep}}/sweep_summary.tsv"
    shell:
        "rich-ocp sweep-summary --hash {wildcards.sweep} --points {params.points}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"
