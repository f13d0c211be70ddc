"""The report's table of contents and figure captions (odv.experiments.reproduce)."""

from odv.experiments.reproduce import figure, with_contents


def test_contents_link_every_section_once():
    md = "# Title\n\nintro\n\n## A b, c (d)\n\ntext\n\n### E1_dob\n\n## A b, c (d)\n\n#### x\n"
    out = with_contents(md)
    head, rest = out.split("## Contents", 1)
    assert head == "# Title\n\nintro\n\n"
    toc = rest.split("\n## ", 1)[0]
    assert "- [A b, c (d)](#a-b-c-d)" in toc
    assert "  - [E1_dob](#e1_dob)" in toc
    assert "(#a-b-c-d-1)" in toc  # a repeated title gets GitHub's numbered anchor
    assert "[x]" not in toc  # only ## and ###
    assert out.endswith(md[md.index("## A"):])


def test_figure_has_its_caption_under_it():
    lines = figure("E1/fig12.png", "Fig. 12: the estimate.")
    assert lines[0] == "![Fig. 12](E1/fig12.png)"
    assert lines[2] == "*Fig. 12: the estimate.*"


def test_the_runs_table_of_a_robot_that_renders_some_components_only():
    """An arm of four joints renders four components (here fz, nx, ny, nz): odv simulate's
    table shows the force and moment as vectors, as for six (it read f_y and failed)."""
    from odv.experiments.outputs import metrics_table

    est = {c: {"nrms_raw": 0.1, "nrms_vs_filtered": 0.05, "rms_truth": 1.0}
           for c in ("fz", "nx", "ny", "nz")}
    m = {"estimate": est,
         "estimate_norm": {"force": {"nrms_vs_filtered": 0.04},
                           "torque": {"nrms_vs_filtered": 0.06}},
         "tracking": {"position_rms_m": 1e-4, "heading_rms_rad": 1e-3, "orientation_rms_rad": 2e-3},
         "stability": {"diverged": False, "divergence_time_s": None},
         "torque": {"peak_abs_Nm": [1.0, 2.0, 3.0, 4.0]}}
    table = metrics_table([("four joints", m)])
    header, _, row = table.splitlines()[:3]
    assert "force est. nRMS vs Q-filtered truth" in header and "f_y raw" not in header
    assert row.split(" | ")[2:4] == ["0.040", "0.060"]
    planar = dict(m, estimate={c: est["fz"] for c in ("fy", "fz", "nx")})
    assert "f_y raw" in metrics_table([("SCARA", planar)]).splitlines()[0]
