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
