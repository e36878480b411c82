"""The rich-ocp CLI: help texts, schema, config errors (exit 2, one line, no files)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rich_ocp import cli
from rich_ocp import config as C

from test_config import ERROR_CASES

ROOT = Path(__file__).resolve().parent.parent


def _exe() -> list[str]:
    exe = shutil.which("rich-ocp") or str(Path(sys.executable).parent / "rich-ocp")
    return [exe]


def run_cli(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run(_exe() + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def _all_parsers(parser: argparse.ArgumentParser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _all_parsers(sub)


def test_every_option_and_subcommand_has_help():
    parser = cli.build_parser()
    names = []
    for p in _all_parsers(parser):
        names.append(p.prog)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    assert choice.help, f"{p.prog} {choice.dest}: subcommand without help"
            else:
                assert action.help, f"{p.prog}: option {action.option_strings or action.dest} without help"
    assert "rich-ocp workspace" in names and "rich-ocp figure fig4" in names and "rich-ocp schema" in names


def test_stage_blocks_are_valid_and_cover_workspace():
    assert cli.stage_blocks("workspace") == ("seed", "hand", "pen", "paper", "workspace")
    for st in cli.STAGES.values():
        C.select_blocks(C.Config(), st.blocks)


def test_schema_command_prints_committed_schema():
    r = run_cli("schema")
    assert r.returncode == 0, r.stderr
    assert r.stdout == (ROOT / "configs" / "schema.json").read_text()
    r = run_cli("schema", "--check", "configs/schema.json")
    assert r.returncode == 0, r.stderr


def test_schema_check_detects_stale_file(tmp_path):
    stale = tmp_path / "schema.json"
    stale.write_text("{}\n")
    assert cli.main(["schema", "--check", str(stale)]) == 1
    assert cli.main(["schema", "--out", str(stale)]) == 0
    assert cli.main(["schema", "--check", str(stale)]) == 0


def test_show_config_merges_files_json_and_set(capsys):
    rc = cli.main(["show-config", "--config", "configs/config.yaml", "--config", "configs/quick.yaml",
                   "--config-json", json.dumps({"friction": {"mu": 0.4, "c_max": 5.0}}),
                   "--set", "friction.mu=0.6"])
    assert rc == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert shown["friction"] == {"mu": 0.6, "c_max": 5.0, "model": "pyramid"}
    assert shown["workspace"]["step_deg"] == C.load_config([ROOT / "configs" / "quick.yaml"]).workspace.step_deg


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_config_errors_via_cli(case, tmp_path):
    override, needles = ERROR_CASES[case]
    out = tmp_path / "out"
    r = run_cli("workspace", "--set", override, "--out", str(out))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr
    for needle in needles:
        assert needle in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []  # nothing written, no temp dir left


def test_friction_mu_zero_names_key_and_range(tmp_path):
    r = run_cli("workspace", "--set", "friction.mu=0", "--out", str(tmp_path / "ws"))
    assert r.returncode != 0
    assert "friction.mu" in r.stderr and "(0, 5]" in r.stderr
    assert not (tmp_path / "ws").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--config-json", "{not json"], "--config-json is not valid JSON"),
        (["--config-json", "[1, 2]"], "--config-json must be a JSON object"),
        (["--config-json", '{"pen": {"radius": 0.5}}'], "pen.radius = 0.5 is out of range"),
        (["--config", "missing.yaml"], "config file not found: missing.yaml"),
        (["--set", "friction.mu"], "bad override"),
    ],
)
def test_other_user_errors(args, needle, capsys, tmp_path):
    rc = cli.main(["workspace", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_stage_failure_leaves_no_outputs(tmp_path, monkeypatch, capsys):
    """A stage that raises a UserError half-way leaves the output directory untouched."""
    out = tmp_path / "ws"
    out.mkdir()
    (out / "registration.json").write_text("old")

    def failing(args, cfg, out_dir):
        (out_dir / "registration.json").write_text("half")
        (out_dir / "samples.csv").write_text("half")
        raise C.ConfigError("hand.description: file not found")

    st = cli.STAGES["workspace"]
    monkeypatch.setitem(cli.STAGES, "workspace", cli.Stage(st.name, st.help, st.blocks, failing, st.default_out))
    rc = cli.main(["workspace", "--out", str(out)])
    assert rc == 2 and "error: hand.description: file not found" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["registration.json"]
    assert (out / "registration.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ws"]


def test_stage_sees_only_declared_blocks(tmp_path, monkeypatch, capsys):
    seen = {}

    def probe(args, cfg, out_dir):
        seen["pen"] = cfg.pen.radius
        (out_dir / "x.json").write_text(json.dumps(cfg.to_dict()))
        return {"ok": True, "files": [str(out_dir / "x.json")]}

    monkeypatch.setitem(cli.STAGES, "fig4", cli.Stage("fig4", "h", ("pen",), probe, "x", "figure", cli._workspace_dir_arg))
    rc = cli.main(["figure", "fig4", "--set", "pen.radius=0.004", "--out", str(tmp_path / "f")])
    assert rc == 0
    assert seen["pen"] == 0.004
    # paths inside the temporary directory are reported at their published place
    assert json.loads(capsys.readouterr().out) == {"ok": True, "files": [str(tmp_path / "f" / "x.json")]}
    written = json.loads((tmp_path / "f" / "x.json").read_text())
    pen = C.Config().to_dict()["pen"] | {"radius": 0.004}
    assert {k: v for k, v in written.items() if k != "run"} == {"pen": pen}
    # the CLI stamps the stage's provenance under one key, with the hash of the blocks it read
    from rich_ocp.core import provenance

    prov = written["run"]["provenance"]
    assert prov["stage"] == "fig4" and prov["config_hash"] == provenance.config_hash({"pen": pen})
    assert prov["version"] and prov["commit"] and prov["uv_lock_sha256"] and prov["libraries"]["mujoco"]

    def greedy(args, cfg, out_dir):
        return {"mu": cfg.friction.mu}

    monkeypatch.setitem(cli.STAGES, "fig4", cli.Stage("fig4", "h", ("pen",), greedy, "x", "figure", cli._workspace_dir_arg))
    with pytest.raises(C.UndeclaredBlockError, match="stage 'fig4' read config 'friction'"):
        cli.main(["figure", "fig4", "--out", str(tmp_path / "g")])
    assert not (tmp_path / "g").exists()


def test_unknown_subcommand_exits_nonzero():
    r = run_cli("nosuchstage")
    assert r.returncode != 0 and "invalid choice" in r.stderr


def test_cli_import_is_light():
    """`rich-ocp schema`, config errors and the Snakefile must not pay for the heavy stacks:
    stage modules are imported inside their subcommand, never by rich_ocp.config/cli."""
    code = ("import sys, rich_ocp.cli, rich_ocp.config; "
            "print(sorted(m for m in ('scipy', 'mujoco', 'casadi', 'cvxpy', 'matplotlib', 'pandas') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", f"importing the CLI pulls in {r.stdout.strip()}"
