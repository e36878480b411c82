# The hand model: MuJoCo XML of the hand and of the writing scene (rich_ocp/model/hand.py, MjSpec),
# from the hand description (Table I) and the pen registration.


rule hand_model:
    input:
        hand=config["hand"]["description"],
        registration=rules.workspace.output.registration,
    output:
        hand=f"{RESULTS}/hand/hand.xml",
        scene=f"{RESULTS}/hand/scene.xml",
    params:
        cfg=stage_config("hand"),
        workspace=lambda wildcards, input: os.path.dirname(input.registration),
        out=lambda wildcards, output: os.path.dirname(output.hand),
    log:
        logfile("hand_model"),
    benchmark:
        benchfile("hand_model")
    shell:
        "rich-ocp hand --workspace {params.workspace} --config-json {params.cfg:q}"
        " --out {params.out} > {log} 2>&1"
