"""``odv analyze``: flags, config, JSON fields, errors (exit 2, one line naming the input)."""

import json

import pytest

from odv.cli.main import main


def test_json_fields(capsys):
    assert main(["analyze", "one-dof", "--virtual-mass", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"params", "continuous", "sampled"}
    easy = doc["continuous"]["loops"]["easy"]
    assert set(easy) >= {"stable", "poles", "dominant_wn_hz", "dominant_zeta"}
    assert easy["stable"] is False and round(easy["dominant_zeta"], 3) == 0.159
    dob = doc["continuous"]["loops"]["dob"]
    assert dob["stable"] is True and round(dob["dominant_wn_hz"], 2) == 0.5
    assert doc["params"]["d_d"] == pytest.approx(2 * 0.7 * 3.141592653589793)
    assert doc["sampled"]["dt"] == 0.002 and doc["sampled"]["delay_samples"] == 0


def test_flags_override_config(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text("mass = 20.0\nvirtual_mass = 15.0\ndelay_samples = 3\n")
    assert main(["analyze", "one-dof", "--config", str(cfg), "--dt-ms", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["params"]["virtual_mass"] == 15.0 and doc["params"]["dt"] == 0.001
    assert doc["sampled"]["delay_samples"] == 3
    assert doc["continuous"]["loops"]["easy"]["stable"] is True


@pytest.mark.parametrize(
    "argv,start",
    [
        (["--mass", "-1"], "error: --mass: mass: must be in [0.001, 10000] kg (got -1.0)"),
        (["--q-zeta", "0"], "error: --q-zeta: q_zeta: must be in [0.001, 100]"),
        (["--phase-margin-deg", "95"], "error: --phase-margin-deg: phase_margin_deg:"),
        (["--delay-samples", "-2"], "error: --delay-samples: delay_samples: must be >= 0"),
    ],
)
def test_bad_flags(argv, start, capsys):
    assert main(["analyze", "one-dof", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(start) and err.count("\n") == 1


def test_unknown_config_key(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("virtul_mass = 3.0\n")
    assert main(["analyze", "one-dof", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {cfg}: virtul_mass: unknown key")
    assert "virtual_mass" in err


def test_bad_value_in_config_names_file(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("q_zeta = -1.0\n")
    assert main(["analyze", "one-dof", "--config", str(cfg)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {cfg}: q_zeta: must be in [0.001, 100]")


@pytest.mark.parametrize("text", ["", "# every line commented out\n# virtual_mass = 3.0\n"])
@pytest.mark.parametrize("sub", ["one-dof", "stability-map"])
def test_empty_config_is_refused(tmp_path, capsys, text, sub):
    """An empty --config ran the defaults (exit 0) while an empty scenario is refused: one
    line naming the file, exit 2, nothing written."""
    cfg = tmp_path / "empty.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["analyze", sub, "--config", str(cfg), "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.err == (f"error: --config: {cfg}: is empty (a --config file sets at least one "
                       "OneDofParams field, e.g. virtual_mass = 3.0)\n")
    assert cap.out == "" and not out.exists()


def test_missing_config(capsys, tmp_path):
    assert main(["analyze", "one-dof", "--config", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_table_output(capsys):
    assert main(["analyze", "one-dof"]) == 0
    out = capsys.readouterr().out
    assert "| easy | NO | 0.109 | 0.159 |" in out


def test_stability_map_cli(tmp_path, capsys):
    argv = ["analyze", "stability-map", "--ratios", "8", "--max-delay", "3", "--out", str(tmp_path)]
    assert main(argv) == 0
    csv = (tmp_path / "stability_map.csv").read_text().splitlines()
    assert len(csv) == 1 + 8 * 4
    assert (tmp_path / "stability_map.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["analyze", "stability-map", "--ratios", "1"]) == 2
    assert "--ratios" in capsys.readouterr().err


def test_write_one_dof_results(tmp_path):
    from odv.analysis import OneDofParams, write_one_dof_results

    paths = write_one_dof_results(tmp_path, OneDofParams())
    names = {
        "fig7_md15.png",
        "fig8_md1.png",
        "one_dof.json",
        "one_dof.md",
        "stability_map.png",
        "stability_map.csv",
    }
    assert set(paths) == names and all((tmp_path / n).stat().st_size > 0 for n in names)
    doc = json.loads((tmp_path / "one_dof.json").read_text())
    fig8 = doc["cases"]["fig8_md1"]["continuous"]["loops"]
    assert round(fig8["easy"]["dominant_zeta"], 3) == 0.159 and not fig8["easy"]["stable"]
    fig7 = doc["cases"]["fig7_md15"]["continuous"]["loops"]
    assert fig7["easy"]["stable"] and fig7["dob"]["stable"]
