# The paper's claims one by one: the sensitivity runs, the claims table with the
# force decomposition and headline numbers, and fig_claims; `snakemake results/claims/claims.csv`.
# Helpers (claims_inputs, claims_args, ...) are in claims_helpers.smk.


rule claims_sensitivity:
    input:
        unpack(lambda wildcards: path_inputs(CLAIMS_PATH)),
    output:
        csv=f"{RESULTS}/claims/sensitivity/sensitivity.csv",
        summary=f"{RESULTS}/claims/sensitivity/sensitivity.json",
    params:
        cfg=claims_sensitivity_config,
        out=lambda wildcards, output: os.path.dirname(output.csv),
    log:
        logfile("claims_sensitivity"),
    benchmark:
        benchfile("claims_sensitivity")
    shell:
        "rich-ocp claims-sensitivity --registration {input.registration} --grasp {input.grasp}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule claims:
    input:
        unpack(claims_inputs),
    output:
        claims=report(
            f"{RESULTS}/claims/claims.csv",
            caption="../report/claims.rst",
            category="Claims",
            labels={"table": "claims"},
        ),
        decomposition=report(
            f"{RESULTS}/claims/force_decomposition.csv",
            caption="../report/force_decomposition.rst",
            category="Claims",
            labels={"table": "force decomposition"},
        ),
        savings=f"{RESULTS}/claims/savings.csv",
        xi_decomposition=f"{RESULTS}/claims/xi_decomposition.csv",
        headline=report(
            f"{RESULTS}/claims/headline.csv",
            caption="../report/headline.rst",
            category="Claims",
            labels={"table": "headline numbers"},
        ),
        rst=f"{RESULTS}/claims/report.rst",
        summary=f"{RESULTS}/claims/summary.json",
    params:
        cfg=stage_config("claims"),
        args=claims_args,
        out=lambda wildcards, output: os.path.dirname(output.claims),
    log:
        logfile("claims"),
    benchmark:
        benchfile("claims")
    shell:
        "rich-ocp claims {params.args} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig_claims:
    input:
        savings=rules.claims.output.savings,
        decomposition=rules.claims.output.decomposition,
        xi_decomposition=rules.claims.output.xi_decomposition,
    output:
        png=report(
            f"{RESULTS}/figures/fig_claims.png",
            caption="../report/fig_claims.rst",
            category="Figures",
            labels={"figure": "claims"},
        ),
        pdf=f"{RESULTS}/figures/fig_claims.pdf",
        csv=f"{RESULTS}/figures/fig_claims.csv",
    params:
        cfg=stage_config("fig_claims"),
        claims=lambda wildcards, input: os.path.dirname(input.savings),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig_claims"),
    benchmark:
        benchfile("fig_claims")
    shell:
        "rich-ocp figure fig_claims --claims {params.claims} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"


CLAIMS_TARGETS = (
    [f"{RESULTS}/claims/claims.csv", f"{RESULTS}/figures/fig_claims.png", f"{RESULTS}/figures/fig_disturbance.png"]
    if CLAIMS_SIM_PATHS and CLAIMS_PATH in SIM_PATHS and DISTURBANCE_PATH in SIM_PATHS
    else []
)
