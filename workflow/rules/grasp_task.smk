# The grasp chosen for the writing task (beyond the paper; rich_ocp/study/grasp_task.py, docs/sweep.md):
# a sweep over grasps, one grasp-task job per grasp (the OCP and the hand-mode RICH LP on every
# path of grasp_task.paths), sized from the benchmarks like the sweep's jobs so that it runs on
# SLURM unchanged; `snakemake results/figures/fig_grasp_task.png`.
# Helpers (GRASP_TASK_POINTS, grasp_task_point_inputs, ...) are in grasp_task_helpers.smk.


rule grasp_task_select:
    input:
        samples=rules.grasp.output.samples,
        candidates=rules.grasp.output.candidates,
        summary=rules.grasp.output.summary,
    output:
        selection=f"{GRASP_TASK_DIR}/selection.csv",
        grasps=expand(f"{GRASP_TASK_DIR}/grasps/{{point}}.json", point=GRASP_TASK_POINTS),
    params:
        cfg=stage_config("grasp-task-select"),
        grasp=lambda wildcards, input: os.path.dirname(input.summary),
        out=lambda wildcards, output: os.path.dirname(output.selection),
    log:
        f"{RESULTS}/logs/grasp_task/select.log",
    benchmark:
        f"{RESULTS}/benchmarks/grasp_task/select.tsv"
    shell:
        "rich-ocp grasp-task-select --grasp {params.grasp} --config-json {params.cfg:q} --out {params.out}"
        " > {log} 2>&1"


rule grasp_task_point:
    input:
        unpack(grasp_task_point_inputs),
    output:
        metrics=f"{GRASP_TASK_DIR}/points/{{point}}/metrics.csv",
        summary=f"{GRASP_TASK_DIR}/points/{{point}}/point.json",
    wildcard_constraints:
        point="|".join(GRASP_TASK_POINTS) if GRASP_TASK_POINTS else "NO_POINTS",
    params:
        cfg=grasp_task_point_config,
        out=lambda wildcards, output: os.path.dirname(output.metrics),
    threads: 1
    resources:
        **bench_resources("grasp_task_point"),
    log:
        f"{RESULTS}/logs/grasp_task/point_{{point}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/grasp_task/point_{{point}}.tsv"
    shell:
        "MUJOCO_GL=egl rich-ocp grasp-task --point {wildcards.point} --grasp {input.grasp}"
        " --registration {input.registration} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule grasp_task_summary:
    input:
        selection=rules.grasp_task_select.output.selection,
        metrics=expand(f"{GRASP_TASK_DIR}/points/{{point}}/metrics.csv", point=GRASP_TASK_POINTS),
    output:
        table=report(
            f"{GRASP_TASK_DIR}/table.csv",
            caption="../report/grasp_task_table.rst",
            category="Grasp for the task",
            labels={"table": "grasp task"},
        ),
        spearman=report(
            f"{GRASP_TASK_DIR}/spearman.csv",
            caption="../report/grasp_task_spearman.rst",
            category="Grasp for the task",
            labels={"table": "Spearman"},
        ),
        summary=f"{GRASP_TASK_DIR}/summary.json",
    params:
        cfg=stage_config("grasp-task-summary"),
        study=lambda wildcards, input: os.path.dirname(input.selection),
        out=lambda wildcards, output: os.path.dirname(output.table),
    resources:
        **bench_resources("grasp_task_summary"),
    log:
        f"{RESULTS}/logs/grasp_task/summary.log",
    benchmark:
        f"{RESULTS}/benchmarks/grasp_task/summary.tsv"
    shell:
        "rich-ocp grasp-task-summary --study {params.study} --config-json {params.cfg:q} --out {params.out}"
        " > {log} 2>&1"


rule fig_grasp_task:
    input:
        table=rules.grasp_task_summary.output.table,
        summary=rules.grasp_task_summary.output.summary,
    output:
        png=report(
            f"{RESULTS}/figures/fig_grasp_task.png",
            caption="../report/fig_grasp_task.rst",
            category="Figures",
            labels={"figure": "grasp task"},
        ),
        pdf=f"{RESULTS}/figures/fig_grasp_task.pdf",
        csv=f"{RESULTS}/figures/fig_grasp_task.csv",
    params:
        cfg=stage_config("fig_grasp_task"),
        study=lambda wildcards, input: os.path.dirname(input.table),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_grasp_task"),
    benchmark:
        benchfile("fig_grasp_task")
    shell:
        "rich-ocp figure fig_grasp_task --study {params.study} --config-json {params.cfg:q} --out {params.out}"
        " > {log} 2>&1"
