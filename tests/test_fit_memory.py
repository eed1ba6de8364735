"""Issue 18 item 12: a fit that cannot fit in memory is refused BEFORE the work, with a message that says
how many points the family can take on this machine (200 000 map rows made ``fit --family mls`` ask
for 420 GB and die with a RESOURCE_EXHAUSTED traceback). Nothing large is allocated here: the map has
200 000 points (a few MB), the check runs before any fitting."""

from __future__ import annotations

import re

import numpy as np
import pytest

import jturbo
from jturbo import resources
from jturbo.cli import main
from jturbo.compressor import registry
from jturbo.maps import CompressorMap, MapMeta
from testpaths import CANONICAL

GB = 1e9


def big_map(n_lines=200, per_line=1000) -> CompressorMap:
    speeds = np.repeat(np.linspace(50000.0, 150000.0, n_lines), per_line)
    t = np.tile(np.linspace(0.2, 0.9, per_line), n_lines)
    q = 0.4 * t * speeds / 150000.0
    pr = 1.0 + 3.0 * (speeds / 150000.0) ** 2 * (1.0 - t**2)
    return CompressorMap(speeds, q, pr, meta=MapMeta(kind="compressor", name="200k synthetic", T_ref_K=298.0,
                                                     p_ref_Pa=1e5, diameter_m=0.076))


@pytest.fixture
def sixteen_gb(monkeypatch):
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: int(16 * GB))


@pytest.mark.parametrize("family", ["mls", "hybrid", "mlp", "mlp_model1"])
def test_a_fit_too_large_for_this_machine_is_refused_before_the_work(sixteen_gb, family):
    m = big_map()
    with pytest.raises(resources.InsufficientMemoryError) as e:
        jturbo.fit(m, family=family)
    msg = str(e.value)
    assert "200000-point map" in msg and "16 GB available" in msg
    n_max = int(re.search(r"enough for about (\d+) points", msg).group(1))
    fam = registry.get_family(family)
    budget = resources.USABLE_FRACTION * 16 * GB
    # the stated capacity is the largest point count whose estimate fits the budget
    assert 0 < n_max < m.n_points
    assert fam.fit_memory_bytes(n_max, m.n_lines) <= budget < fam.fit_memory_bytes(n_max + 1, m.n_lines)


def test_estimates_grow_with_the_points_as_the_kernels_do():
    mls, mlp = registry.get_family("mls"), registry.get_family("mlp")
    # MLS: pairs of padded nodes (quadratic); MLP: starts x points (linear)
    assert mls.fit_memory_bytes(200000, 200) / mls.fit_memory_bytes(20000, 200) == pytest.approx(100.0)
    assert mlp.fit_memory_bytes(200000, 200) / mlp.fit_memory_bytes(20000, 200) == pytest.approx(10.0)
    half = registry.get_family("mlp", n_starts=192)
    assert half.fit_memory_bytes(1000, 10) == pytest.approx(0.5 * mlp.fit_memory_bytes(1000, 10))
    # the closed-form families give no estimate (linear, small): never refused
    assert registry.get_family("canova").fit_memory_bytes(20000, 200) is None


def test_a_small_map_passes_the_check_on_a_small_machine(monkeypatch):
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: int(1 * GB))
    m = jturbo.read_map(CANONICAL / "gt35v_compressor.csv")
    need = resources.check_fit_memory(registry.get_family("mls"), m)
    assert need is not None and need < 0.8 * GB


def test_available_memory_is_read_from_this_machine():
    avail = resources.available_memory_bytes()
    assert avail is None or 1e7 < avail < 1e15


def test_cli_refuses_in_one_line_exit_2(sixteen_gb, capsys, tmp_path):
    m = big_map(n_lines=50, per_line=400)  # 20 000 rows: MLS needs ~360 GB
    path = tmp_path / "big.csv"
    jturbo.io.write_map(m, path)
    code = main(["fit", str(path), "--family", "mls"])
    out, err = capsys.readouterr()
    assert code == 2 and not out
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "mls fit of this 20000-point map" in err and "enough for about" in err


def test_the_lab_reports_a_family_too_large_for_this_machine_as_failed_before_the_work(monkeypatch):
    """``jturbo compare`` on a map too large for a family: that family FAILS with the memory message (no
    fit is started, no RESOURCE_EXHAUSTED), the others are compared as usual."""
    from jturbo.data import sample_path
    from jturbo.lab.compare import compare

    m = jturbo.read_map(sample_path())
    fam = registry.get_family("mls")
    need = fam.fit_memory_bytes(m.n_points, m.n_lines)
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: int(need))  # 80 % of it is usable
    c = compare(m, families="mls", protocols="in_map", sanity=None, curves=False)
    rows = c.metrics[c.metrics.family == "mls"]
    assert len(rows) and (rows.status == "failed").all()
    assert all("would need about" in msg and f"{m.n_points}-point map" in msg for msg in rows.message)
    assert any(f["family"] == "mls" for f in c.failures)
