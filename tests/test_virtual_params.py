"""Parameters of the virtual object: validation, TOML loading, Table III consistency."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from odv.config import from_mapping
from odv.errors import ParameterError
from odv.virtual import VirtualObjectParams, table3_params


@pytest.mark.parametrize(
    ("key", "value", "rule"),
    [
        ("mass", -1.0, "> 0"),
        ("mass", 0.0, "> 0"),
        ("inertia_G", [1.0, 1.0, 3.0], "triangle"),
        ("inertia_G", [1.0, -1.0, 1.0], "positive definite"),
        ("inertia_G", [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "symmetric"),
        ("K_P", [1.0, -2.0, 1.0], "semi-definite"),
        ("D_Theta", [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "semi-definite"),
        ("gravity_v", [0.0, 9.81], "shape"),
        ("compliance_axes", "B", "one of"),
        ("orientation_law", "rpy", "one of"),
        ("R_OC", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], "rotation"),
        ("euler_sin_min", 1.5, "< 1"),
        ("handling_points_G", [[0.0, 1.0]], "3-vectors"),
    ],
)
def test_invalid_parameters_name_the_field_and_rule(key, value, rule):
    with pytest.raises(ParameterError) as err:
        VirtualObjectParams(**{key: value})
    assert err.value.key == key
    assert rule in err.value.problem


def test_from_mapping_accepts_lists_and_rejects_unknown_keys():
    data = {
        "mass": 2.0,
        "inertia_G": [[0.2, 0.01, 0.0], [0.01, 0.3, 0.0], [0.0, 0.0, 0.4]],
        "K_P": [100.0, 200.0, 300.0],
        "gravity_v": [0.0, 0.0, -9.81],
        "compliance_axes": "C",
        "orientation_law": "quaternion",
        "handling_points_G": [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]],
    }
    p = from_mapping(VirtualObjectParams, data)
    assert p.inertia_G.shape == (3, 3) and p.K_P[1, 1] == 200.0
    assert p.handling_points_G.shape == (2, 3)
    with pytest.raises(ValueError):
        p.K_P[0, 0] = 1.0  # stored read-only
    with pytest.raises(ParameterError, match="unknown key"):
        from_mapping(VirtualObjectParams, {"mas": 1.0})
    with pytest.raises(ParameterError) as err:
        from_mapping(VirtualObjectParams, {"mass": -3.0}, prefix="virtual_object")
    assert err.value.key == "virtual_object.mass"


def test_table3_disc_inertia():
    """^G I_G of Table III is a uniform disc m = 15 kg, r = 0.15 m with its axis along X_G."""
    m, r = 15.0, 0.15
    p = table3_params("E2")
    assert p.mass == m
    expected = np.diag([m * r**2 / 2, m * r**2 / 4, m * r**2 / 4])
    # Table III prints three significant digits
    np.testing.assert_allclose(p.inertia_G, expected, rtol=2e-3)


def _zeta_wn(mass: float, d: float, k: float) -> tuple[float, float]:
    """zeta, wn of 1/(m s^2 + d s + k) from its poles (ct.damp reports each real pole of an
    overdamped pair with zeta = 1, so the pair's zeta is formed from s1 + s2 and s1 s2)."""
    s1, s2 = ct.poles(ct.tf([1.0], [mass, d, k]))
    wn = float(np.sqrt((s1 * s2).real))
    return float(-(s1 + s2).real / (2.0 * wn)), wn


@pytest.mark.parametrize("experiment", ["E1", "E2"])
def test_table3_impedances_have_damping_ratio_about_1_2(experiment):
    p = table3_params(experiment)
    m = p.mass
    for i in range(3):
        zeta, _ = _zeta_wn(m, p.D_P[i, i], p.K_P[i, i])
        assert zeta == pytest.approx(1.2, abs=0.01), (experiment, "translation", i, zeta)
    # about the disc's axis X_G (the main rotational axis: the spindle in E2)
    zeta, _ = _zeta_wn(p.inertia_G[0, 0], p.D_Theta[0, 0], p.K_Theta[0, 0])
    assert zeta == pytest.approx(1.2, abs=0.02), (experiment, zeta)
    # about the diameters the inertia is half, so zeta = 1.2 * sqrt(2)
    zeta_d, _ = _zeta_wn(p.inertia_G[1, 1], p.D_Theta[1, 1], p.K_Theta[1, 1])
    assert zeta_d == pytest.approx(1.2 * np.sqrt(2.0), abs=0.03)
