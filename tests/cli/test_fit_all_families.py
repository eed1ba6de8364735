"""``jturbo fit`` for EVERY registered family x every output mode (text, ``--json``, ``--out DIR``).

Issue 19: ``fit --family mls`` and ``--family hybrid`` crashed in text mode (their parameters are nested
dicts). The parametrisation is over the compressor and turbine registries, so a new family is covered
automatically. Each family is fitted once (tests/fit_cache.py, a small iteration cap) and the real CLI
(:func:`jturbo.cli.main`) renders all three modes from that fit: ``jturbo.api.fit`` is replaced by a
function that checks the family and options the CLI asked for and returns the cached fit. The two
families that crashed also run one real, unpatched ``jturbo fit`` in text mode.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import fit_cache as fc
import jturbo.api
from jturbo.cli import main

MODES = ("text", "json", "out")


def _tolist(tree):
    if isinstance(tree, dict):
        return {k: _tolist(v) for k, v in tree.items()}
    a = np.asarray(tree, float)
    return [float(x) if np.isfinite(x) else None for x in a.ravel()] if a.ndim else float(a)


def _flat(tree, prefix=""):
    """(dotted name, value or list) of every leaf of a nested parameter dict."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _flat(v, f"{prefix}.{k}" if prefix else str(k))
    else:
        yield prefix, tree


@pytest.fixture
def cached_fit(monkeypatch):
    """Make ``jturbo.api.fit`` return the cached fit of the family the CLI asks for."""
    calls = []

    def fake_fit(m, family=None, direction=None, **options):
        calls.append((family, direction, options))
        assert options == {"max_steps": fc.MAX_STEPS}
        return fc.family_fit(family)

    monkeypatch.setattr(jturbo.api, "fit", fake_fit)
    return calls


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _expected_code(fit) -> int:
    return 0 if fit.converged else 1


def _check_json(obj, fit, name):
    assert obj["family"] == name and obj["direction"] == fit.direction
    assert obj["converged"] is bool(fit.converged)
    flat = dict(_flat(_tolist(fit.params)))
    got = dict(_flat({k: v for k, v in obj["params"].items() if k != "std"}))
    assert set(got) == set(flat)
    for key, want in flat.items():
        if key.startswith("eff.") and not fit.has_efficiency:
            assert got[key] is None or all(v is None for v in got[key]), key
            continue
        np.testing.assert_allclose(np.asarray(got[key], float), np.asarray(want, float), rtol=1e-12, err_msg=key)
    assert [mt["output"] for mt in obj["metrics"]][0] in ("pressure_ratio", "mass_flow")
    assert all(np.isfinite(mt["rms_pct"]) for mt in obj["metrics"])


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", fc.family_params())
def test_every_family_in_every_output_mode(capsys, tmp_path, cached_fit, name, mode):
    fit = fc.family_fit(name)
    argv = ["fit", fc.map_path(name), "--family", name, "--max-steps", fc.MAX_STEPS]
    out_dir = tmp_path / "result"
    if mode == "json":
        argv.append("--json")
    elif mode == "out":
        argv += ["--out", out_dir]
    code, out, err = _run(capsys, argv)
    assert "Traceback" not in err
    assert code == _expected_code(fit), err
    assert len(cached_fit) == 1 and cached_fit[0][0] == name
    if mode == "json":
        _check_json(json.loads(out), fit, name)  # exactly one JSON document on stdout
        return
    # the text report: every parameter appears (by its dotted name), values printed, no dict repr
    assert f"family     {name}" in out and "in-map errors" in out
    assert "{" not in out.split("in-map errors")[0]
    for key, val in _flat(_tolist(fit.params)):
        if key.startswith("eff.") and not fit.has_efficiency:
            continue
        assert key in out, key
        if not isinstance(val, list):
            assert f"{val:.6g}" in out, key
        elif f"{key}[0]" not in out:  # a long array (stored points) is summarised in one row
            assert f"{key}  " in out and f"{len(val)} values" in out, key
        elif val[0] is not None:
            assert f"{val[0]:.6g}" in out, key
    if mode == "out":
        assert (out_dir / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        _check_json(json.loads((out_dir / "params.json").read_text()), fit, name)
        rows = (out_dir / "metrics.csv").read_text().splitlines()
        assert rows[0] == "output,mean_pct,std_pct,rms_pct,max_pct,n" and len(rows) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mls", "hybrid"])
def test_real_fit_in_text_mode_of_the_families_that_crashed(capsys, name):
    """Unpatched ``jturbo fit --family mls|hybrid`` (text) on the bundled map: a report, not a TypeError."""
    code, out, err = _run(capsys, ["fit", fc.COMPRESSOR_MAP, "--family", name, "--max-steps", fc.MAX_STEPS])
    assert "Traceback" not in err and "TypeError" not in err
    assert code in (0, 1), err  # 1: the capped fit may stop before converging; the report is complete
    assert f"family     {name}" in out and "in-map errors" in out and "pressure_ratio" in out
    assert "trend" in out  # the nested parameters, by dotted name
