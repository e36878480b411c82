"""Config system: defaults, merging, one-line errors, schema equivalence, io and progress."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rich_ocp import config as C
from rich_ocp.config import Config, ConfigError, from_dict, load_config
from rich_ocp.core.errors import UserError
from rich_ocp.core.io import atomic_outputs, read_json, write_json
from rich_ocp.core.progress import Progress

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"

# (override, substrings the one-line message must contain). One case per error kind.
ERROR_CASES = {
    "unknown_top": ("frction.mu=1", ["'frction'", "friction", "workspace", "seed"]),
    "unknown_nested": ("friction.muu=1", ["'friction.muu'", "c_max", "model", "mu"]),
    "wrong_type": ("friction.mu=abc", ["friction.mu", '"abc"', "number"]),
    "wrong_type_int": ("seed=1.5", ["seed", "1.5", "integer"]),
    "out_of_range": ("friction.mu=0", ["friction.mu", "= 0", "(0, 5]"]),
    "out_of_range_negative": ("friction.mu=-0.5", ["friction.mu", "-0.5", "(0, 5]"]),
    "bad_enum": ("friction.model=cones", ["friction.model", '"cones"', "pyramid", "cone"]),
    "bad_enum_element": ("hand.writing_fingers=[thumb, index, pinky]",
                         ["hand.writing_fingers[2]", '"pinky"', "thumb, index, middle, ring"]),
    "bad_vector_length": ("paper.normal=[1.0, 0.0]", ["paper.normal", "2 elements", "3"]),
    "zero_vector": ("paper.normal=[0, 0, 0]", ["paper.normal", "zero vector"]),
    "repeated": ("hand.writing_fingers=[thumb, thumb, index]", ["hand.writing_fingers", "distinct"]),
    "block_not_mapping": ("pen=3", ["pen", "mapping", "radius"]),
}


def test_config_yaml_lists_every_default():
    data = C.read_config_file(CONFIGS / "config.yaml")
    assert data == Config().to_dict(), "configs/config.yaml must equal the dataclass defaults"


def test_quick_yaml_is_valid_and_smaller():
    cfg = load_config([CONFIGS / "config.yaml", CONFIGS / "quick.yaml"])
    assert cfg.workspace.step_deg > Config().workspace.step_deg
    assert cfg.workspace.cell_mm > Config().workspace.cell_mm


def test_defaults_and_types():
    cfg = load_config()
    assert cfg == Config()
    assert isinstance(cfg.hand.description, Path)
    assert cfg.hand.writing_fingers == ("thumb", "index", "middle")
    assert cfg.friction.model == "pyramid"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.friction.mu = 2.0  # type: ignore[misc]


def test_round_trip():
    cfg = load_config(overrides=["friction.mu=0.7", "hand.internal_finger=middle", "seed=3"])
    assert from_dict(cfg.to_dict()) == cfg
    assert json.loads(json.dumps(cfg.to_dict())) == cfg.to_dict()


def test_merge_order(tmp_path):
    a = tmp_path / "a.yaml"
    b = tmp_path / "b.json"
    a.write_text("friction: {mu: 0.5, c_max: 20.0}\nworkspace: {step_deg: 15}\n")
    b.write_text(json.dumps({"friction": {"mu": 0.6}}))
    cfg = load_config([a, b], ["workspace.step_deg=30"])
    assert cfg.friction.mu == 0.6  # later file wins
    assert cfg.friction.c_max == 20.0  # merged, not replaced
    assert cfg.workspace.step_deg == 30.0  # overrides last
    assert cfg.workspace.cell_mm == Config().workspace.cell_mm  # missing -> default
    cfg = load_config([a], {"friction": {"model": "cone"}})
    assert (cfg.friction.mu, cfg.friction.model) == (0.5, "cone")


def test_override_values_are_yaml():
    cfg = load_config(overrides=["paper.eps_v=1e-4", "paper.normal=[0, 0, 1]",
                                 "hand.writing_fingers=[thumb, index, ring]"])
    assert cfg.paper.eps_v == pytest.approx(1e-4)
    assert cfg.paper.normal == (0.0, 0.0, 1.0) and all(isinstance(v, float) for v in cfg.paper.normal)
    assert cfg.hand.writing_fingers == ("thumb", "index", "ring")


def test_yaml_files_read_exponent_floats(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("paper:\n  eps_v: 1e-3\n")
    assert load_config([f]).paper.eps_v == pytest.approx(1e-3)


def test_numeric_strings_are_accepted_like_snakemake_passes_them():
    assert from_dict({"friction": {"mu": "0.5"}, "seed": "4"}).friction.mu == 0.5
    assert C.coerce_scalars({"friction": {"mu": "0.5", "model": "cone"}, "bogus": "1"}) == {
        "friction": {"mu": 0.5, "model": "cone"},
        "bogus": "1",
    }


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_error_messages(case):
    override, needles = ERROR_CASES[case]
    with pytest.raises(ConfigError) as exc:
        load_config(overrides=[override])
    msg = str(exc.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"
    assert isinstance(exc.value, UserError)


def test_unknown_key_in_file_names_dotted_key(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("workspace:\n  step_degs: 5\n")
    with pytest.raises(ConfigError, match=r"unknown key 'workspace\.step_degs'; allowed keys at 'workspace': cell_mm, step_deg"):
        load_config([f])


@pytest.mark.parametrize(
    "text, needle",
    [("[1, 2]\n", "mapping"), ("a: [\n", "not valid YAML"), ("", None)],
)
def test_bad_files(tmp_path, text, needle):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    if needle is None:
        assert load_config([f]) == Config()
        return
    with pytest.raises(ConfigError, match=needle) as exc:
        load_config([f])
    assert "\n" not in str(exc.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="config file not found: nowhere.yaml"):
        load_config(["nowhere.yaml"])


@pytest.mark.parametrize("bad", ["friction.mu", "=3", "friction..mu=3"])
def test_bad_override_syntax(bad):
    with pytest.raises(ConfigError, match="override"):
        load_config(overrides=[bad])


def test_range_parse_and_contains():
    r = C.Range.parse("(0, 5]")
    assert not r.contains(0.0) and r.contains(1e-12) and r.contains(5.0) and not r.contains(5.0 + 1e-12)
    assert not r.contains(float("nan"))
    assert str(C.Range.parse("[0, inf)")) == "[0, inf)"
    with pytest.raises(ValueError):
        C.Range.parse("0..5")


# --------------------------------------------------------------------------------------
# Lists of sub-blocks, required fields, check() hooks (what future blocks will use)
# --------------------------------------------------------------------------------------
@C.block
class _Item:
    """A test list item."""

    name: str = C.param(doc="item name")
    kind: str = C.param("line", "item kind", choices=("line", "svg"))
    scale: float = C.param(1.0, "scale", range="(0, 10]")

    def check(self) -> None:
        if self.kind == "svg" and self.scale > 5:
            raise ConfigError(f"scale = {self.scale} is too large for an svg item (at most 5)")


@C.block
class _Holder:
    """A test block with a list of items."""

    items: tuple[_Item, ...] = C.param((), "the items", min_length=0)
    limit: float | None = C.param(None, "optional limit", range="[0, 1]")


def test_tuple_of_sub_blocks():
    h = from_dict({"items": [{"name": "a"}, {"name": "b", "kind": "svg", "scale": 2}]}, _Holder)
    assert h.items == (_Item(name="a"), _Item(name="b", kind="svg", scale=2.0))
    assert C.to_dict(h) == {"items": [{"name": "a", "kind": "line", "scale": 1.0},
                                      {"name": "b", "kind": "svg", "scale": 2.0}], "limit": None}
    assert from_dict({"limit": 0.5}, _Holder).limit == 0.5
    for data, needle in [
        ({"items": [{"name": "a"}, {"kind": "svg"}]}, "missing required key 'items[1].name'"),
        ({"items": [{"name": "a", "colour": 1}]}, "unknown key 'items[0].colour'"),
        ({"items": [{"name": "a", "kind": "png"}]}, "items[0].kind"),
        ({"items": [{"name": "a", "kind": "svg", "scale": 6}]}, "items[0].scale = 6.0 is too large"),
        ({"items": {"name": "a"}}, "items"),
        ({"limit": 2}, "limit = 2 is out of range"),
    ]:
        with pytest.raises(ConfigError) as exc:
            from_dict(data, _Holder)
        assert needle in str(exc.value), str(exc.value)


# --------------------------------------------------------------------------------------
# Schema: one source of truth, and it rejects what the dataclasses reject
# --------------------------------------------------------------------------------------
def test_committed_schema_is_generated():
    assert (CONFIGS / "schema.json").read_text() == C.schema_text(), (
        "configs/schema.json is stale: run `uv run rich-ocp schema --out configs/schema.json`"
    )


def test_schema_mirrors_dataclasses():
    schema = C.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    props = schema["properties"]
    assert set(props) == {f.name for f in dataclasses.fields(Config)}
    assert schema["additionalProperties"] is False
    mu = props["friction"]["properties"]["mu"]
    assert mu["type"] == "number" and mu["exclusiveMinimum"] == 0 and mu["maximum"] == 5 and mu["default"] == 1.0
    assert props["friction"]["properties"]["model"]["enum"] == ["pyramid", "cone"]
    normal = props["paper"]["properties"]["normal"]  # optional vector: array of 3 or null
    assert normal["anyOf"][0]["minItems"] == normal["anyOf"][0]["maxItems"] == 3
    assert normal["anyOf"][1] == {"type": "null"} and normal["default"] is None
    hint = props["hand"]["properties"]["internal_normal_hint"]
    assert hint["minItems"] == hint["maxItems"] == 3
    assert props["seed"] == {"description": "random seed of every stage", "type": "integer", "minimum": 0, "default": 0}
    assert props["hand"]["default"] == Config().to_dict()["hand"]
    jsonschema.validate(Config().to_dict(), schema)


def _schema_accepts(data) -> bool:
    try:
        jsonschema.validate(C.coerce_scalars(data), C.json_schema())
        return True
    except jsonschema.ValidationError:
        return False


def _dataclass_accepts(data) -> bool:
    try:
        from_dict(data)
        return True
    except ConfigError:
        return False


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_schema_rejects_error_cases(case):
    data = C.parse_overrides([ERROR_CASES[case][0]])
    assert not _schema_accepts(data)


# NaN is left out: it is not a JSON value, and JSON Schema's range keywords cannot reject it
# (every comparison with NaN is false, so `exclusiveMinimum: 0` lets it through); the
# dataclasses reject it, which test_nan_is_rejected_with_one_line checks. The Snakefile
# builds the dataclasses before it validates against the schema, so NaN never gets past.
_values = st.one_of(
    st.floats(allow_nan=False, allow_infinity=True, width=32),
    st.integers(-3, 1200),
    st.booleans(),
    st.sampled_from(["pyramid", "cone", "thumb", "ring", "abc", "0.5", "1e-3", "", "-1"]),
    st.none(),
    st.lists(st.sampled_from([0, 0.0, 1.0, -2, "thumb", "index", "middle", "ring", "x"]), max_size=4),
)
_keys = st.sampled_from([
    ("seed",), ("friction", "mu"), ("friction", "c_max"), ("friction", "model"), ("pen", "radius"),
    ("paper", "normal"), ("paper", "c0"), ("workspace", "step_deg"), ("hand", "writing_fingers"),
    ("hand", "internal_finger"), ("hand", "internal_normal_hint"), ("hand", "description"),
    ("pen", "colour"), ("bogus",),
])


@pytest.mark.parametrize("key", ["friction.mu", "friction.c_max", "pen.radius", "paper.c0", "workspace.step_deg"])
def test_nan_is_rejected_with_one_line(key):
    top, sub_ = key.split(".")
    with pytest.raises(ConfigError) as e:
        from_dict({top: {sub_: float("nan")}})
    msg = str(e.value)
    assert key in msg and "\n" not in msg, msg


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_keys, _values), min_size=1, max_size=3))
def test_schema_and_dataclasses_agree(entries):
    data: dict = {}
    for key, value in entries:
        node = data
        for k in key[:-1]:
            node = node.setdefault(k, {})
        node[key[-1]] = value
    assert _schema_accepts(data) == _dataclass_accepts(data), data


# --------------------------------------------------------------------------------------
# Block selection and the undeclared-block guard
# --------------------------------------------------------------------------------------
def test_select_blocks():
    cfg = load_config(overrides=["friction.mu=0.3"])
    sel = C.select_blocks(cfg, ["seed", "friction"])
    assert sel == {"seed": 0, "friction": {"mu": 0.3, "c_max": 10.0, "model": "pyramid"}}
    assert C.select_blocks(cfg.to_dict(), ["friction"]) == {"friction": sel["friction"]}
    with pytest.raises(ConfigError, match="unknown config block 'frictions'"):
        C.select_blocks(cfg, ["frictions"])


def test_restrict_hides_undeclared_blocks():
    cfg = C.restrict(load_config(), ["seed", "pen"], "demo")
    assert cfg.pen.radius == 0.005 and cfg.seed == 0
    with pytest.raises(C.UndeclaredBlockError, match="stage 'demo' read config 'friction'"):
        _ = cfg.friction.mu
    with pytest.raises(C.UndeclaredBlockError):
        float(cfg.workspace)  # type: ignore[arg-type]
    assert set(cfg.to_dict()) == {"seed", "pen"}


# --------------------------------------------------------------------------------------
# io and progress
# --------------------------------------------------------------------------------------
def test_atomic_outputs_success(tmp_path):
    out = tmp_path / "stage"
    out.mkdir()
    (out / "old.txt").write_text("old")
    (out / "keep.txt").write_text("keep")
    with atomic_outputs(out) as tmp:
        assert tmp.parent == tmp_path and tmp != out
        (tmp / "old.txt").write_text("new")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "x.csv").write_text("1")
        assert (out / "old.txt").read_text() == "old"  # nothing visible until success
    assert (out / "old.txt").read_text() == "new"
    assert (out / "keep.txt").read_text() == "keep"
    assert (out / "sub" / "x.csv").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stage"]  # temp dir removed


def test_atomic_outputs_failure_changes_nothing(tmp_path):
    out = tmp_path / "stage"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_outputs(out) as tmp:
            (tmp / "a.csv").write_text("half")
            raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_write_json_numpy(tmp_path):
    f = tmp_path / "x.json"
    data = {"b": np.arange(3), "a": np.float64(0.1), "c": np.int64(2), "d": (1, 2), "e": np.bool_(True),
            "m": np.eye(2), "f": 1 / 3}
    write_json(f, data)
    text = f.read_text()
    assert text.index('"a"') < text.index('"b"')  # sorted keys
    back = read_json(f)
    assert back == {"a": 0.1, "b": [0, 1, 2], "c": 2, "d": [1, 2], "e": True, "m": [[1.0, 0.0], [0.0, 1.0]], "f": 1 / 3}


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_log_lines_not_tty():
    s, clock = io.StringIO(), _Clock()
    with Progress(100, "IK", stream=s, enabled=True, tty=False, clock=clock) as p:
        for _ in range(100):
            clock.t += 0.01
            p.update()
    lines = s.getvalue().splitlines()
    assert 9 <= len(lines) <= 11, lines  # about every 10 %
    assert lines[-1].startswith("IK: 100/100 (100%)") and "ETA" in lines[-1]
    s, clock = io.StringIO(), _Clock()
    with Progress(10**6, "slow", stream=s, enabled=True, tty=False, clock=clock) as p:
        for _ in range(5):
            clock.t += 11.0  # slow: a line every 10 s even though < 10 % done
            p.update()
    assert len(s.getvalue().splitlines()) == 6


def test_progress_tty_bar_and_disabled():
    s, clock = io.StringIO(), _Clock()
    with Progress(4, "grasp", stream=s, enabled=True, tty=True, clock=clock) as p:
        for _ in range(4):
            clock.t += 1.0
            p.update()
    out = s.getvalue()
    assert out.startswith("\rgrasp |") and "4/4 100%" in out and "ETA 00:00" in out and out.endswith("\n")
    s = io.StringIO()
    with Progress(4, "x", stream=s, enabled=False) as p:
        p.update(4)
    assert s.getvalue() == ""


def test_progress_delay_shows_only_slow_work():
    """With `delay`, work that ends sooner prints nothing; slower work reports from the delay
    on (a first line, then the usual ones; on a terminal the bar) and its end."""
    for tty in (False, True):
        s, clock = io.StringIO(), _Clock()
        with Progress(100, "plan", stream=s, enabled=True, tty=tty, clock=clock, delay=2.0) as p:
            for _ in range(100):
                clock.t += 0.019
                p.update()
        assert s.getvalue() == "", tty
    s, clock = io.StringIO(), _Clock()
    with Progress(100, "plan", stream=s, enabled=True, tty=False, clock=clock, delay=2.0) as p:
        for _ in range(100):
            clock.t += 0.05
            p.update()
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("plan: 40/100 (40%)"), lines  # the first update at or past 2 s
    assert lines[-1].startswith("plan: 100/100 (100%)") and 5 <= len(lines) <= 8, lines
    s, clock = io.StringIO(), _Clock()
    with Progress(100, "plan", stream=s, enabled=True, tty=True, clock=clock, delay=2.0) as p:
        for _ in range(100):
            clock.t += 0.05
            p.update()
    out = s.getvalue()
    assert out.startswith("\rplan |") and " 40/100 " in out.split("\r")[1] and "100/100 100%" in out
    assert out.endswith("\n")


def test_second_lp_needs_the_simplex():
    from rich_ocp.config import load_config

    with pytest.raises(ConfigError) as e:
        load_config(overrides=["sim.force_objective=margin_then_min_force", "sim.lp=direct"])
    msg = str(e.value)
    assert "sim.force_objective" in msg and "sim.lp = simplex" in msg and "direct" in msg and "\n" not in msg
    assert load_config(overrides=["sim.force_objective=margin_then_min_force"]).sim.lp == "simplex"
