"""Seed 000 reproduction: Table II rows, the claim predicates, the 12 figures."""
import numpy as np
import pytest

from cosim.studies import seed000
from cosim.studies.sweeps import sweep


def test_claim_predicates_on_synthetic_trends():
    rise = list(np.linspace(300, 330, 10))
    peak = [300, 320, 340, 360, 340, 300, 290, 290, 290, 290]
    flat = [300.0 + 0.1 * i for i in range(10)]
    assert seed000._verdict("increasing", seed000._trend(rise))
    assert not seed000._verdict("increasing", seed000._trend(rise[::-1]))
    assert seed000._verdict("interior_max", seed000._trend(peak))
    assert not seed000._verdict("interior_max", seed000._trend(rise))
    assert seed000._verdict("flat", seed000._trend(flat)) and not seed000._verdict("flat", seed000._trend(peak))
    assert seed000._verdict("increasing_plateau", seed000._trend([300, 320, 335, 345, 350, 351, 351, 351, 351, 351]))
    assert not seed000._verdict("increasing", seed000._trend([None, None, None]))


def test_table_ii_rows_match_individual_runs():
    rows = seed000.table_ii(workers=2)
    assert [r["K_my"] for r in rows] == [t[0] for t in seed000.TABLE_II]
    one = sweep("power-bogie", "K_my", [rows[3]["K_my"]], scheduler="serial")["critical_speed_kmh"][0]
    assert rows[3]["ours_kmh"] == pytest.approx(one)
    r = rows[3]
    assert r["dev_vs_paper_pct"] == pytest.approx(100 * (r["ours_kmh"] - r["paper_kmh"]) / r["paper_kmh"])
    assert "| 100000 | 420.96 | 438.9 |" in seed000.table_ii_markdown(rows)


def test_reproduce_writes_every_figure_and_table(tmp_path):
    res = seed000.reproduce(tmp_path, n_values=4, workers=2)
    for fig in range(3, 9):
        assert (tmp_path / f"fig{fig}.png").stat().st_size > 10_000
    assert len(res["claims"]) == 12 and len(res["sweeps"]) == 12
    assert (tmp_path / "claims.md").read_text().count("\n") == 14
    assert all(len(s["critical_speed_kmh"]) == 4 for s in res["sweeps"].values())
    # 8 + 48 searches of ~15 ms: both batches cheaper here than on a new cluster
    assert res["where"].startswith("Table II: serial, in this process (auto: 8 cases"), res["where"]
    assert "; sweeps: serial, in this process (auto: 48 cases" in res["where"]


def test_parallel_and_serial_sweeps_are_identical():
    vals = [1e5, 5e5, 2e6]
    a = sweep("power-bogie", "K_p", vals, workers=2, scheduler="local")
    b = sweep("power-bogie", "K_p", vals, scheduler="serial")
    assert a.pop("where").startswith("LocalCluster") and b.pop("where").startswith("serial")
    assert a == b
