"""scripts/reproduce_paper.py --quick: the report exists, every claim row has numbers and a
verdict, and the section "Where the paper's claims hold" has its maps and printed equations.

The study runs once per session, started in the background by tests/conftest.py when this
module's tests are selected (tests/helpers/paper.py); the fixture waits for it."""

from __future__ import annotations

import json
import re

import pytest

CLAIM_IDS = ("1a", "1b", "2", "2b", "3a", "3b", "4a", "4b", "4c", "5a", "5b", "5c", "5d")
STUDY_IDS = (
    "rub_kc",
    "rub_ecc",
    "rub_inner_vs_rub",
    "rub_inner_kc",
    "rub_inner_width",
    "rub_outer_vs_rub",
    "rub_outer_kc",
    "rub_outer_width",
)


#: the study is a subprocess (tests/helpers/paper.py)
pytestmark = [pytest.mark.ros]


@pytest.fixture(scope="module")
def report():
    from tests.helpers import paper

    r, out = paper.result(timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "REPORT.md" in r.stdout
    return out, (out / "REPORT.md").read_text()


def _claim_rows(text):
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if line.startswith("| ") and len(cells) == 8 and cells[0] in CLAIM_IDS:
            rows[cells[0]] = cells
    return rows


def test_every_claim_has_a_row_with_numbers_and_a_verdict(report):
    _, text = report
    rows = _claim_rows(text)
    assert set(rows) == set(CLAIM_IDS), sorted(rows)
    for cid, (_, claim, paper, ours, verdict, note, where, printed) in rows.items():
        assert claim and paper
        assert re.search(r"\d", ours) and "n/a" not in ours, (cid, ours)
        assert verdict in ("yes", "no", "partly"), (cid, verdict)
        if verdict != "yes":
            assert len(note) > 20, (cid, "a claim that does not reproduce needs the reason")
        assert where and where != "not run", (cid, where)
        assert printed and printed != "not run", (cid, printed)


def test_report_details_table3_resolution_and_figures(report):
    out, text = report
    # Table 3 at our resolution: eight lines with the paper's values and ours
    for v in ("185.10", "370.21", "555.31", "740.22", "294.99", "589.80", "884.79", "1179.60"):
        assert v in text
    assert "Δf = 1 Hz" in text
    assert "1x amplitude of the disk (x) versus k_c and versus e" in text
    assert "raw ratio" in text and "env ratio" in text
    assert "Chaos check" in text and "Healthy run-up" in text
    for sid in STUDY_IDS:
        for body in ("disk", "bearing_left"):
            name = f"fig_{sid}_{body}.png"
            assert f"]({name})" in text
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    claims = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in claims] == list(CLAIM_IDS)


def test_table3_lines_are_on_the_kinematic_frequencies(report):
    out, _ = report
    claims = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    for cid in ("1a", "1b"):
        m = re.search(r"max error ([\d.]+) %", claims[cid]["ours"])
        assert (
            m and float(m.group(1)) < 0.12
        )  # even at 1 Hz resolution, the interpolated lines sit on theory


def test_where_the_claims_hold_section_maps_and_printed_equations(report):
    out, text = report
    assert "## Where the paper's claims hold" in text
    assert "### The paper's equations as printed" in text
    for name in ("regime_speed", "regime_kc", "regime_ecc", "regime_healthy"):
        assert f"]({name}.png)" in text
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the printed equations were integrated for every case in both scalings
    for case in ("k0:", "k1:", "k3:", "e1:", "e3:"):
        for scaling in ("printed", "consistent"):
            assert re.search(rf"\| {case}[^|]*\| {scaling} \|[^|]*\|[^|]*\| ok \|", text), (
                case,
                scaling,
            )
    assert "What matched and what did not" in text
    claims = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    for cid in CLAIM_IDS:
        c = claims[cid]
        assert c["where_it_holds"] and c["printed_equations"], cid
        assert c["at_paper_point_regime_grid"] in ("holds", "does not hold", "n/a"), cid
    # the paper's own point, as the studies measure it: claim 2 does not hold there
    assert claims["2"]["at_paper_point_regime_grid"] == "does not hold"
