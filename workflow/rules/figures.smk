# Figs. 6-8 (writing simulation, Sec. IV) and one mp4 per run.
# Fig. 7 draws the path named `triangle`, Fig. 8 the path named `logo` (entries of `paths:`),
# one figure row per mode of FIG_MODES; Fig. 6 renders their hand-mode runs with RICH.

FIG_MODES = ["object", "hand"]
FIG_PATHS = {"fig7": "triangle", "fig8": "logo"}
VIDEO_RUNS = [("object", "rich"), ("hand", "rich")]  # default videos, per path of Fig. 6


for _fig, _path in FIG_PATHS.items():

    rule:
        name:
            _fig
        input:
            runs=expand(f"{RESULTS}/sim/{_path}/{{mode}}_{{variant}}.csv", mode=FIG_MODES, variant=SIM_VARIANTS),
            registration=rules.workspace.output.registration,
        output:
            png=report(
                f"{RESULTS}/figures/{_fig}.png",
                caption=f"../report/{_fig}.rst",
                category="Figures",
                labels={"figure": _fig},
            ),
            pdf=f"{RESULTS}/figures/{_fig}.pdf",
            csv=f"{RESULTS}/figures/{_fig}.csv",
        params:
            cfg=stage_config(_fig),
            fig=_fig,
            modes=",".join(FIG_MODES),
            sim=lambda wildcards, input: os.path.dirname(input.runs[0]),
            workspace=lambda wildcards, input: os.path.dirname(input.registration),
            out=lambda wildcards, output: os.path.dirname(output.png),
        log:
            logfile(_fig),
        benchmark:
            benchfile(_fig)
        shell:
            "rich-ocp figure {params.fig} --sim {params.sim} --modes {params.modes}"
            " --workspace {params.workspace} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


rule fig6:
    input:
        hand=config["hand"]["description"],
        triangle=f"{RESULTS}/sim/triangle/hand_rich.csv",
        logo=f"{RESULTS}/sim/logo/hand_rich.csv",
        registration=rules.workspace.output.registration,
    output:
        png=report(
            f"{RESULTS}/figures/fig6.png",
            caption="../report/fig6.rst",
            category="Figures",
            labels={"figure": "fig6"},
        ),
        pdf=f"{RESULTS}/figures/fig6.pdf",
        csv=f"{RESULTS}/figures/fig6.csv",
    params:
        cfg=stage_config("fig6"),
        triangle=lambda wildcards, input: os.path.dirname(input.triangle),
        logo=lambda wildcards, input: os.path.dirname(input.logo),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        out=lambda wildcards, output: os.path.dirname(output.png),
    log:
        logfile("fig6"),
    benchmark:
        benchfile("fig6")
    shell:
        "MUJOCO_GL=egl rich-ocp figure fig6 --triangle {params.triangle} --logo {params.logo}"
        " --mode hand --variant rich --workspace {params.workspace}"
        " --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


# The run's recorded poses (<mode>_<variant>_frames.npz) are written beside its CSV by the
# simulate rule (not a declared output of it); the CSV stands for them here.
rule video:
    input:
        hand=config["hand"]["description"],
        csv=f"{RESULTS}/sim/{{path}}/{{mode}}_{{variant}}.csv",
        registration=rules.workspace.output.registration,
    output:
        mp4=f"{RESULTS}/video/{{path}}/{{mode}}_{{variant}}.mp4",
    wildcard_constraints:
        path="|".join(SIM_PATHS) if SIM_PATHS else "NO_PATHS",
        mode="|".join(SIM_MODES),
        variant="|".join(SIM_VARIANTS),
    params:
        cfg=stage_config("render"),
        sim=lambda wildcards, input: os.path.dirname(input.csv),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        out=lambda wildcards, output: os.path.dirname(output.mp4),
    log:
        f"{RESULTS}/logs/video/{{path}}_{{mode}}_{{variant}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/video/{{path}}_{{mode}}_{{variant}}.tsv"
    shell:
        "MUJOCO_GL=egl rich-ocp render --sim {params.sim} --mode {wildcards.mode} --variant {wildcards.variant}"
        " --workspace {params.workspace} --config-json {params.cfg:q} --out {params.out} > {log} 2>&1"


_have = set(SIM_PATHS)
FIG_TARGETS = [f"{RESULTS}/figures/{f}.png" for f, p in FIG_PATHS.items() if p in _have]
if {"triangle", "logo"} <= _have:
    FIG_TARGETS.append(f"{RESULTS}/figures/fig6.png")
FIG_TARGETS += [
    f"{RESULTS}/video/{p}/{m}_{v}.mp4" for p in ("triangle", "logo") if p in _have for m, v in VIDEO_RUNS
]
