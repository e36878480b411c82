# The price of robustness (rich_ocp/ocp/stage.py margin_study, rich_ocp/figures/fig_ocp_margin.py):
# the OCP at friction margins 0, 0.25, 0.5, 1 and 2 N on the triangle and the logo, and its figure.
# Ten full-size OCP solves (minutes): not in `rule all`; `snakemake fig_ocp_margin` makes it.

MARGIN_PATHS = [p for p in ("triangle", "logo") if p in SIM_PATHS]


rule ocp_margin:
    input:
        hand=config["hand"]["description"],
        registration=rules.workspace.output.registration,
        grasp=rules.grasp.output.summary,
        lp_rich=expand(f"{RESULTS}/sim/{{path}}/object_rich.csv", path=MARGIN_PATHS),
    output:
        table=f"{RESULTS}/ocp_margin/table.csv",
        summary=f"{RESULTS}/ocp_margin/summary.json",
    params:
        cfg=paths_config("ocp-margin", MARGIN_PATHS),
        paths=" ".join(MARGIN_PATHS),
        sim=lambda wildcards, input: os.path.dirname(os.path.dirname(input.lp_rich[0])),
        out=lambda wildcards, output: os.path.dirname(output.table),
    log:
        logfile("ocp_margin"),
    benchmark:
        benchfile("ocp_margin")
    shell:
        "rich-ocp ocp-margin --paths {params.paths} --registration {input.registration} --grasp {input.grasp}"
        " --sim {params.sim} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig_ocp_margin:
    input:
        table=rules.ocp_margin.output.table,
    output:
        png=report(
            f"{RESULTS}/figures/fig_ocp_margin.png",
            caption="../report/fig_ocp_margin.rst",
            category="Figures",
            labels={"figure": "ocp_margin"},
        ),
        pdf=f"{RESULTS}/figures/fig_ocp_margin.pdf",
        csv=f"{RESULTS}/figures/fig_ocp_margin.csv",
    params:
        cfg=stage_config("fig_ocp_margin"),
        study=lambda wildcards, input: os.path.dirname(input.table),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_ocp_margin"),
    benchmark:
        benchfile("fig_ocp_margin")
    shell:
        "rich-ocp figure fig_ocp_margin --study {params.study} --config-json {params.cfg:q} --out {params.out}"
        " > {log} 2>&1"
