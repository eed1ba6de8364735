"""``import jturbo`` stays light (issue 26): no matplotlib, pandas, scipy, tqdm, no lab, and it writes
nothing (the compilation cache is switched on by the commands and jturbo.fit, not by the import). Checked
in a fresh interpreter, where sys.modules shows what the import really loaded."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "pandas", "scipy", "tqdm", "jturbo.lab", "jturbo.cli")

_CHILD = """
import json, sys
import jturbo
import jturbo.api, jturbo.metrics, jturbo.runtime
import jax
print(json.dumps({"loaded": sorted(m for m in sys.modules if m.split(".")[0] in %r or m in %r),
                  "cache_dir": jax.config.jax_compilation_cache_dir,
                  "x64": bool(jax.config.jax_enable_x64),
                  "names": [n for n in jturbo.__all__ if not hasattr(jturbo, n)]}))
"""


def test_import_jturbo_loads_no_heavy_module_and_writes_nothing(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), XDG_CACHE_HOME=str(tmp_path), HOME=str(tmp_path))
    for name in ("JTURBO_CACHE_DIR", "JTURBO_JAX_CACHE", "JTURBO_JAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR",
                 "MPLCONFIGDIR"):
        env.pop(name, None)
    roots = tuple(m for m in HEAVY if "." not in m)
    code = _CHILD % (roots, HEAVY)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout.strip().splitlines()[-1])
    assert [m for m in d["loaded"] if m.split(".")[0] in roots or m in HEAVY] == []
    assert d["cache_dir"] is None and d["x64"] is True and d["names"] == []
    assert list(tmp_path.iterdir()) == []  # no cache folder, nothing else in the (fake) home


def test_lab_metrics_are_the_low_modules():
    """jturbo.api no longer imports the lab for its metrics; the lab re-exports the same objects."""
    from jturbo import metrics
    from jturbo.lab import metrics as lab_metrics

    assert lab_metrics.error_stats is metrics.error_stats
    assert lab_metrics.MetricsInputError is metrics.MetricsInputError
