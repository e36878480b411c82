"""Named layouts of the vectors an actuation passes across its boundary (rich_ocp/sim/schema.py
Layout; state, reference, parameters, auxiliaries, the LP's rows and solution, the sensors'
entries): they read and write by name and fail loudly, the modes' compiled functions take and
give vectors of exactly their layouts' sizes, the C glue's sizes are the layouts', a reference
table of the wrong width is refused, the sensors' fields are where MuJoCo puts them, and no
raw numeric offset into these vectors is left in rich_ocp/sim/*.py."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from rich_ocp.sim.schema import LP_ROWS, LP_SOLUTION, N_LP_ROWS, Layout, LayoutError
from tests.conftest import QUICK, quick_inputs

SIM = Path(__file__).resolve().parents[1] / "rich_ocp" / "sim"
LAYOUT = Layout("test", [("a", 3), ("b", ()), ("M", (2, 3)), ("N", (2, 2), "F")])


# --------------------------------------------------------------------------------------
# The Layout class
# --------------------------------------------------------------------------------------
def test_fields_by_name_numpy_and_casadi():
    assert LAYOUT.size == 14 and LAYOUT.names == ("a", "b", "M", "N")
    assert (LAYOUT.offset("b"), LAYOUT.offset("M"), LAYOUT.offset("N")) == (3, 4, 10)
    v = np.arange(14.0)
    view = LAYOUT.view(v)
    assert view["b"] == 3.0
    np.testing.assert_array_equal(view["M"], [[4, 5, 6], [7, 8, 9]])          # row by row
    np.testing.assert_array_equal(view["N"], [[10, 12], [11, 13]])            # column by column
    np.testing.assert_array_equal(LAYOUT.pack({"a": v[:3], "b": 3.0, "M": view["M"], "N": view["N"]}), v)
    table = LAYOUT.zeros(5)
    LAYOUT.view(table[1:3])["M"] = np.ones((2, 3))
    assert table[1:3, 4:10].sum() == 12 and table.sum() == 12
    s = ca.SX.sym("s", 14)
    sv = LAYOUT.view(s)
    f = ca.Function("f", [s], [sv["b"], sv["M"], sv["N"], ca.vertcat(*LAYOUT.rows(s, "M"))])
    b, M, N, rows = (np.asarray(x) for x in f(v))
    assert b == 3.0
    np.testing.assert_array_equal(M, view["M"])
    np.testing.assert_array_equal(N, view["N"])
    np.testing.assert_array_equal(rows.ravel(), v[4:10])
    packed = LAYOUT.pack({"a": sv["a"], "b": sv["b"], "M": sv["M"], "N": sv["N"]})
    np.testing.assert_array_equal(np.asarray(ca.Function("g", [s], [packed])(v)).ravel(), v)
    repl = LAYOUT.replace(s, {"b": ca.SX(-1)})
    np.testing.assert_array_equal(np.asarray(ca.Function("h", [s], [repl])(v)).ravel(), np.r_[v[:3], -1, v[4:]])


def test_layout_errors_are_loud():
    with pytest.raises(LayoutError, match=r"layout 'test' has no field 'c'; its fields: a, b, M, N"):
        LAYOUT.view(np.zeros(14))["c"]
    with pytest.raises(LayoutError, match="by field name, not by position: 3"):
        LAYOUT.view(np.zeros(14))[3]
    with pytest.raises(LayoutError, match=r"has 15 entries, layout 'test' has 14"):
        LAYOUT.view(np.zeros(15))
    with pytest.raises(LayoutError, match=r"has 13 entries, layout 'test' has 14"):
        LAYOUT.view(ca.SX.sym("s", 13))
    with pytest.raises(LayoutError, match="missing fields N; unknown fields c"):
        LAYOUT.pack({"a": np.zeros(3), "b": 0.0, "M": np.zeros(6), "c": 1.0})
    with pytest.raises(LayoutError, match="field 'a' takes 3 entries, got 4"):
        LAYOUT.pack({"a": np.zeros(4), "b": 0.0, "M": np.zeros(6), "N": np.zeros(4)})
    with pytest.raises(LayoutError, match="field 'M' takes 6 entries"):
        LAYOUT.view(np.zeros(14))["M"] = np.zeros(5)
    with pytest.raises(LayoutError, match="given twice"):
        Layout("twice", [("a", 1), ("a", 2)])


# --------------------------------------------------------------------------------------
# The modes' layouts, their compiled functions and the C glue
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sessions(quick_reg, quick_grasp):
    from rich_ocp import config as C
    from rich_ocp.sim import hand_mode, object_mode

    cfg = C.load_config(QUICK)
    inputs = quick_inputs(cfg, quick_reg, quick_grasp)
    return cfg, inputs, {"object": object_mode.session(inputs, cfg), "hand": hand_mode.session(inputs, cfg)}


def _replay_actuation(cfg, inputs):
    from rich_ocp.controller import desired_wrench
    from rich_ocp.sim import replay
    from rich_ocp.sim.scene import build_scene

    sc = build_scene(inputs.desc, inputs.reg, cfg, "hand")
    return replay.build(sc, inputs.desc, cfg, desired_wrench(inputs.reg, cfg), kp=1.0, kd=0.1, law="object_fb")[0]


def test_the_functions_take_and_give_their_layouts(sessions):
    cfg, inputs, ses = sessions
    acts = [s.act for s in ses.values()] + [_replay_actuation(cfg, inputs)]
    for act in acts:
        cmd = act.command
        names = [cmd.name_in(i) for i in range(cmd.n_in())]
        sizes = {n: cmd.numel_in(i) for i, n in enumerate(names)}
        assert sizes["i4"] == act.state_layout.size and sizes["i5"] == act.ref_layout.size, act.name
        assert sizes["i6"] == max(1, act.par_layout.size) and sizes["i8"] == LP_SOLUTION.size, act.name
        assert cmd.numel_out(2) == act.state_layout.size, act.name
        if act.lp_rows is not None:
            assert act.lp_rows.numel_out(0) == LP_ROWS.size and act.lp_rows.numel_out(1) == act.aux_layout.size
            assert sizes["i7"] == act.aux_layout.size
        act.check()
        assert act.ref.shape[1] == act.ref_layout.size


def test_a_reference_of_the_wrong_width_is_refused(sessions):
    _, _, ses = sessions
    s = ses["object"]
    bad = np.zeros((5, s.act.ref_layout.size + 1))
    with pytest.raises(LayoutError, match=r"object_rich: a reference row has 27 entries, layout 'object reference' "
                                          r"has 26: p, v, a, pen_down, t, writing, w_add, f_ext, ik_update, freeze"):
        s.run(bad, 0)
    with pytest.raises(LayoutError, match=r"the initial state has 61 entries, layout 'object state' has 62"):
        s.act.check(state0=np.zeros(61))


def _c_defines(path: Path) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"#define\s+(RICH_LP_\w+)\s+(\d+)", path.read_text())}


def test_the_c_glue_uses_the_layouts():
    d = _c_defines(SIM / "native" / "lp.h")
    assert d["RICH_LP_NLAM"] == LP_SOLUTION.width("lam") == LP_ROWS.shape("M")[1]
    assert d["RICH_LP_D"] == LP_SOLUTION.offset("d") and d["RICH_LP_NX"] == LP_SOLUTION.size
    assert LP_ROWS.offset("b") == d["RICH_LP_NLAM"] * N_LP_ROWS and LP_ROWS.shape("M")[0] == N_LP_ROWS
    step = (SIM / "native" / "step.c").read_text()
    assert "rows + RICH_LP_NLAM * c->nrow" in step            # b after M (LP_ROWS)
    assert "x[RICH_LP_D]" in step and not re.search(r"\bx\[3\]|\d\s*\*\s*c->nrow", step)


def test_the_sensor_fields_are_where_mujoco_puts_them(sessions):
    """After a short hold, each writing finger's contact sensors against MuJoCo's contact list:
    ``found`` iff its distal body touches the pen, the largest-force contact's position and
    normal are one of those contacts'."""
    import mujoco

    cfg, inputs, ses = sessions
    s = ses["hand"]
    s.advance(s.act.ref, s.act.k0, s.info["n_settle"] // 2)
    m, d, sc = s.scene.model, s.data0, s.scene
    mujoco.mj_forward(m, d)
    touching = 0
    for i, f in enumerate(sc.fingers):
        body = m.body(f"{f}_link4").id
        cons = [d.contact[j] for j in range(d.ncon)
                if {m.geom_bodyid[d.contact[j].geom1], m.geom_bodyid[d.contact[j].geom2]} == {body, sc.pen_body}]
        assert (sc.read(d.sensordata, f"tip{i}", "found") > 0) == bool(cons)
        assert (sc.read(d.sensordata, f"slip{i}", "found") > 0) == bool(cons)
        if cons:
            touching += 1
            pos, nrm = sc.read(d.sensordata, f"slip{i}", "pos"), sc.read(d.sensordata, f"slip{i}", "normal")
            assert min(np.linalg.norm(c.pos - pos) for c in cons) < 1e-12
            assert min(np.linalg.norm(np.abs(c.frame[:3]) - np.abs(nrm)) for c in cons) < 1e-12
    assert touching == 3
    for name in sc.sensors:
        assert sc.sensor_layouts[name].size == sc.sensor(name)[1]
    with pytest.raises(LayoutError, match="has no sensor 'tip9'"):
        sc.read(d.sensordata, "tip9", "pos")


# --------------------------------------------------------------------------------------
# No raw offsets into these vectors in rich_ocp/sim
# --------------------------------------------------------------------------------------
BOUNDARY = {"state", "state0", "state_new", "ref", "par", "aux", "lp", "acc", "sens", "sensordata", "rows", "qpos",
            "qvel", "xfrc", "ctrl", "code", "st", "a"}
"""The names the actuation's vectors go by in rich_ocp/sim (the Symbols' and Actuation's
attributes, the steppers' and the functions' arguments, and the old short aliases)."""


def _int_constants(node: ast.AST) -> bool:
    """Whether an index expression holds an integer literal (f-strings' parts aside)."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, ast.JoinedStr):
            continue
        if isinstance(n, ast.Constant) and type(n.value) is int:
            return True
        stack.extend(ast.iter_child_nodes(n))
    return False


def _name(node: ast.AST) -> str | None:
    return node.attr if isinstance(node, ast.Attribute) else node.id if isinstance(node, ast.Name) else None


def raw_offsets(source: str, filename: str = "<src>") -> list[str]:
    """Integer-literal subscripts of the actuation's vectors (``ref[24]``, ``a[55:58]``,
    ``S.state[13 + 12 * i:25 + 12 * i]``), and plain aliases that would hide them
    (``st = S.state``)."""
    out = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Subscript) and _name(node.value) in BOUNDARY and _int_constants(node.slice):
            out.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
        elif (isinstance(node, ast.Assign) and _name(node.value) in BOUNDARY
              and any(isinstance(t, ast.Name) and t.id not in BOUNDARY for t in node.targets)):
            out.append(f"{filename}:{node.lineno}: alias {ast.unparse(node)}")
    return sorted(out, key=lambda s: (int(s.split(":")[1]), s))


def test_no_raw_offsets_in_sim():
    found = [x for p in sorted(SIM.glob("*.py")) for x in raw_offsets(p.read_text(), p.name)]
    assert found == [], "\n".join(found)


def test_the_offset_check_finds_raw_offsets():
    src = ("def law(S, ref, a):\n    vec = S.state\n    x = ref[24] + a[55:58] + S.state[13 + 12 * i:25 + 12 * i]\n"
           "    return ref['p'] + S.state[f'jac{i + 1}'] + S.qpos[scene.qadr] + vec[2]\n")
    assert raw_offsets(src) == ["<src>:2: alias vec = S.state", "<src>:3: S.state[13 + 12 * i:25 + 12 * i]",
                                "<src>:3: a[55:58]", "<src>:3: ref[24]"]
