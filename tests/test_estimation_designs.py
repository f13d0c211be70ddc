"""The filter designs kept on disk: bit for bit scipy's, computed once, and a file that cannot
be read computed again with a warning (never a failure)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal as sig

from odv.estimation import designs
from odv.estimation.filters import _sampled, discretise, q_filter_coeffs, sq_filter_coeffs

WN, ZETA, DT = 2 * np.pi * 10.0, 1.2, 0.002


@pytest.fixture
def store(tmp_path, monkeypatch):
    """designs.json in a temporary directory, this process's copy and memo dropped."""
    p = tmp_path / "designs.json"
    monkeypatch.setattr(designs, "path", lambda: p)
    designs.forget()
    _sampled.cache_clear()
    yield p
    designs.forget()
    _sampled.cache_clear()


def _scipy(num_s, den_s, method="foh"):
    numd, dend, _ = sig.cont2discrete((np.array(num_s), np.array(den_s)), DT, method=method)
    return np.ravel(numd), np.ravel(dend)


@pytest.mark.parametrize("method", ["foh", "zoh", "tustin"])
def test_a_stored_design_is_scipys_bit_for_bit_in_a_new_process(store, method):
    num_s, den_s = sq_filter_coeffs(WN, ZETA)
    first = discretise((num_s, den_s), DT, method)
    assert store.is_file()
    designs.forget()
    _sampled.cache_clear()
    again = discretise((num_s, den_s), DT, method)  # read from the file
    numd, dend = _scipy(num_s, den_s, method)
    for got in (first, again):
        np.testing.assert_array_equal(got[1], dend / dend[0])
        np.testing.assert_array_equal(got[0][-numd.size:], numd / dend[0])


def test_each_design_is_computed_once(store):
    calls = []

    def compute():
        calls.append(1)
        return [np.array([1.0, 0.1]), np.array([1.0 / 3.0])]

    a = designs.cached("test", (1.0, "x"), compute)
    designs.forget()
    b = designs.cached("test", (1.0, "x"), compute)
    c = designs.cached("test", (1.0, "y"), compute)  # other inputs: another design
    assert len(calls) == 2
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert b[1][0] == 1.0 / 3.0 and len(c) == 2


def test_a_store_keeps_the_designs_another_process_stored_meanwhile(store):
    """Each store rewrites the whole file: from a copy read before another process stored
    its designs, that process's would be lost (test runs on several cores, odv reproduce's
    workers)."""
    designs.cached("test", ("a",), lambda: [np.array([1.0])])
    stale = dict(designs._load())  # this process's copy, before the other one stores
    designs.forget()  # the other process: reads the file, stores "b"
    designs.cached("test", ("b",), lambda: [np.array([2.0])])
    designs._table = stale  # back to this one: stores "c"
    designs.cached("test", ("c",), lambda: [np.array([3.0])])
    kept = json.loads(store.read_text())["designs"]
    assert sorted(json.loads(key)[2][0] for key in kept) == ["a", "b", "c"]


def test_the_newest_designs_are_kept(store, monkeypatch):
    monkeypatch.setattr(designs, "_MAX", 3)
    for k in range(5):
        designs.cached("test", (float(k),), lambda k=k: [np.array([k])])
    kept = json.loads(store.read_text())["designs"]
    assert [json.loads(key)[2][0] for key in kept] == [2.0, 3.0, 4.0]


@pytest.mark.parametrize("text", [
    "", '{"format": 1, "designs": {"k": [[1.0, 2', "[1, 2, 3]\n",
    '{"format": 1, "designs": {"k": [["a"]]}}\n', '{"format": 99, "designs": {}}\n',
    "\x00\x01binary",
])
def test_an_unreadable_file_is_computed_again_with_one_warning(store, capsys, text):
    store.write_text(text)
    num, den = discretise(q_filter_coeffs(WN, ZETA), DT)
    err = capsys.readouterr().err
    assert err.count("warning: odv: filter-design cache") == 1 and "computed again" in err
    numd, dend = _scipy(*q_filter_coeffs(WN, ZETA))
    np.testing.assert_array_equal(den, dend / dend[0])
    doc = json.loads(store.read_text())  # rewritten whole, readable
    assert doc["format"] == designs._FORMAT and len(doc["designs"]) == 1


def test_a_file_that_can_be_neither_read_nor_written_warns_once(store, capsys):
    """A directory where the file should be: every design computed (scipy's), one warning in
    all, nothing written, no failure."""
    store.mkdir()
    for zeta in (0.7, 1.0, 1.2):
        G = q_filter_coeffs(WN, zeta)
        num, den = discretise(G, DT)
        np.testing.assert_array_equal(den, (lambda nd: nd[1] / nd[1][0])(_scipy(*G)))
    err = capsys.readouterr().err
    assert err.count("warning: odv: filter-design cache") == 1, err
    assert "computed again" in err and "rebuilt" not in err
    assert store.is_dir() and not any(store.iterdir())


def _corrupt(text: str, kind: str) -> str | bytes:
    doc = json.loads(text)
    (key, (num, den)), = doc["designs"].items()
    if kind == "bytes":
        return bytes(range(128, 256)) * 8
    if kind == "digit":  # the last digit of one coefficient that changes its value
        s = repr(den[1])
        # (a 17th significant digit one lower can be the same double: then the one before it)
        den[1] = next(float(t) for i in range(len(s) - 1, -1, -1) if s[i] in "123456789"
                      and float(t := s[:i] + str(int(s[i]) - 1) + s[i + 1:]) != den[1])
    elif kind == "nan":
        num[0] = float("nan")
    elif kind == "huge":
        return text.replace(repr(den[1]), "1" + "0" * 400, 1)
    elif kind == "one array":
        doc["designs"][key] = [num]
    elif kind == "empty arrays":
        doc["designs"][key] = [[], []]
    elif kind == "longer":
        den += [0.5, 0.25]
    elif kind == "zero denominator":
        doc["designs"][key] = [num, [0.0, 0.0, 0.0]]
    return json.dumps(doc)


@pytest.mark.parametrize("kind", ["bytes", "digit", "nan", "huge", "one array",
                                  "empty arrays", "longer", "zero denominator"])
def test_a_damaged_design_is_never_used(store, capsys, kind):
    """A file damaged into another readable one (a changed digit, a coefficient that is not
    finite, an array lost or grown) or into bytes that are not text: the design is computed
    again, bit for bit scipy's, with one warning; the file is rewritten whole."""
    G = q_filter_coeffs(WN, ZETA)
    discretise(G, DT)
    damaged = _corrupt(store.read_text(), kind)
    (store.write_bytes if isinstance(damaged, bytes) else store.write_text)(damaged)
    designs.forget()
    _sampled.cache_clear()
    capsys.readouterr()
    num, den = discretise(G, DT)
    numd, dend = _scipy(*G)
    np.testing.assert_array_equal(den, dend / dend[0])
    np.testing.assert_array_equal(num[-numd.size:], numd / dend[0])
    err = capsys.readouterr().err
    assert err.count("warning: odv: filter-design cache") == 1 and "computed again" in err
    designs.forget()
    assert len(designs._load()) == 1  # rewritten whole, readable


def test_an_unwritable_place_leaves_the_designs_computed(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(designs, "path", lambda: tmp_path / "a-file" / "designs.json")
    (tmp_path / "a-file").write_text("not a directory")
    designs.forget()
    _sampled.cache_clear()
    try:
        num, den = discretise(q_filter_coeffs(WN, ZETA), DT)
    finally:
        designs.forget()
        _sampled.cache_clear()
    np.testing.assert_array_equal(den, _scipy(*q_filter_coeffs(WN, ZETA))[1])
    assert capsys.readouterr().err == ""


def test_a_run_and_its_metrics_do_not_import_scipy_signal():
    """With the designs stored (the first process stores them), building the cycle, the run,
    the ideal-object run and the Q-filtered truth leave scipy.signal unimported."""
    code = ("import sys\n"
            "from odv.experiments.scenario import load_scenario\n"
            "from odv.experiments.runner import run_scenario, simulate_ideal\n"
            "from odv.experiments.metrics import filtered_truths\n"
            "sc = load_scenario('E2', ['run.duration=0.05'])\n"
            "r = run_scenario(sc)\n"
            "simulate_ideal(sc)\n"
            "filtered_truths(r, r.rendered)\n"
            "print('scipy.signal' in sys.modules)\n")
    outs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.strip() for _ in range(2)]
    assert outs[1] == "False"
