"""Strict config loading: unknown keys named with a suggestion, errors carry the dotted path."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from odv import validation as v
from odv.config import apply_overrides, from_mapping, load_toml, write_atomic
from odv.errors import ParameterError


@dataclass(frozen=True)
class Inner:
    mass: float = 1.0
    inertia: object = (1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "mass", v.positive("mass", self.mass, "kg"))
        object.__setattr__(self, "inertia", v.inertia("inertia", self.inertia))


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    body: Inner = field(default_factory=Inner)


def test_nested_tables_build_nested_dataclasses():
    out = from_mapping(Outer, {"name": "a", "body": {"mass": 2.0}})
    assert out.body.mass == 2.0 and out.name == "a"
    np.testing.assert_array_equal(out.body.inertia, np.eye(3))


def test_unknown_key_is_named_with_the_nearest_valid_one():
    with pytest.raises(ParameterError) as exc:
        from_mapping(Outer, {"body": {"mas": 2.0}})
    assert str(exc.value) == "body.mas: unknown key; did you mean 'mass'?"


def test_invalid_value_error_names_path_rule_and_value():
    with pytest.raises(ParameterError) as exc:
        from_mapping(Outer, {"body": {"mass": -1.0}})
    assert str(exc.value) == "body.mass: must be > 0 kg (got -1.0)"


@pytest.mark.parametrize(
    "inertia, rule",
    [
        ([1.0, 1.0, -1.0], "positive definite"),
        ([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "symmetric"),
        ([1.0, 1.0, 3.0], "triangle inequality"),
        ([1.0, float("nan"), 1.0], "finite"),
        ([1.0, 1.0], "shape"),
    ],
)
def test_inertia_rules(inertia, rule):
    with pytest.raises(ParameterError, match=rule):
        from_mapping(Inner, {"inertia": inertia})


def test_overrides_parse_toml_values_and_create_tables():
    data = apply_overrides({"body": {"mass": 1.0}}, ["body.mass=3.5", "name=abc", "a.b=[1, 2]"])
    assert data == {"body": {"mass": 3.5}, "name": "abc", "a": {"b": [1, 2]}}
    with pytest.raises(ParameterError, match="key=value"):
        apply_overrides({}, ["novalue"])


def test_load_toml_reports_missing_file_and_syntax(tmp_path):
    with pytest.raises(ParameterError, match="no such file"):
        load_toml(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = [1,\n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_toml(bad)


def test_write_atomic_leaves_no_partial_file_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    write_atomic(target, "first")

    with pytest.raises(TypeError):
        write_atomic(target, 12345)  # type: ignore[arg-type]
    assert target.read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]
