"""rich_ocp.model.registration: one typed reader of registration.json with one error message for a
missing or malformed file, a lossless round trip of the documented keys, read-only vectors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rich_ocp.cli import main
from rich_ocp.model.registration import Registration, RegistrationError


def test_round_trip_keeps_the_documented_keys(quick_reg_file, tmp_path):
    data = json.loads(quick_reg_file.read_text())
    reg = Registration.load(quick_reg_file)
    assert set(reg.to_dict()) == set(data)            # the JSON keeps its documented keys
    reg.write(tmp_path / "r.json")
    again = Registration.load(tmp_path / "r.json")
    for k, v in reg.to_dict().items():
        w = again.to_dict()[k]
        if isinstance(v, float):
            assert v == w, k
        else:
            assert json.dumps(v) == json.dumps(w), k
    assert np.array_equal(reg.nominal_q, np.asarray(data["nominal_q"])) and reg.nominal_q.shape == (3, 4)
    assert reg.fingers == tuple(data["fingers"])
    with pytest.raises(ValueError):
        reg.p_r[0] = 1.0                               # vectors are read-only


def _broken(quick_reg_file, tmp_path, edit):
    data = json.loads(quick_reg_file.read_text())
    edit(data)
    p = tmp_path / "registration.json"
    p.write_text(json.dumps(data))
    return p


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.pop("p_r"), ["'p_r'", "missing"]),
    (lambda d: d.update(nominal_q=[[0.0] * 4] * 2), ["'nominal_q'", "3 x 4"]),
    (lambda d: d.update(pen_radius="thin"), ["'pen_radius'", "number"]),
    (lambda d: d.update(fingers=["thumb"]), ["'fingers'"]),
    (lambda d: d.update(paper_normal=[0.0, float("nan"), 1.0]), ["'paper_normal'", "finite"]),
])
def test_malformed_file_one_message(quick_reg_file, tmp_path, edit, words):
    p = _broken(quick_reg_file, tmp_path, edit)
    with pytest.raises(RegistrationError) as ei:
        Registration.load(p)
    msg = str(ei.value)
    assert str(p) in msg and "rich-ocp workspace" in msg and "\n" not in msg
    for w in words:
        assert w in msg


def test_missing_and_non_json(tmp_path):
    with pytest.raises(RegistrationError, match="does not exist"):
        Registration.load(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(RegistrationError, match="not valid JSON"):
        Registration.load(tmp_path / "bad.json")


@pytest.mark.parametrize("stage", ["grasp", "simulate", "hand"])
def test_every_stage_gives_the_same_error(tmp_path, capsys, stage):
    """The grasp, simulate and hand-model stages read the registration through the one reader."""
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "registration.json").write_text("[]")
    args = {"grasp": ["grasp", "--workspace", str(ws)],
            "simulate": ["simulate", "--path", "triangle", "--registration", str(ws / "registration.json")],
            "hand": ["hand", "--workspace", str(ws)]}[stage]
    rc = main(args + ["--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("error: registration file") and "malformed" in err and "rich-ocp workspace" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
