"""jturbo.lab.parallel.compare_shared: families shared between this process and a one-worker pool.

Truth: the one-process comparison of the same families (same rows, same numbers, same order), and the
process ids the lab records per family (who fitted what).
"""

from __future__ import annotations

import os
from concurrent.futures.process import BrokenProcessPool

import pytest
from lab_families import Broken, Quadratic, synthetic_map

from jturbo.lab.compare import compare
from jturbo.lab.figures import family_figure_name
from jturbo.lab.parallel import compare_shared, make_executor

#: a registry family (travels to the worker by name) and two test families (objects: fitted here)
FAMILIES = ("mueller", Quadratic(), Broken(nan_below=55000.0))
NAMES = ["mueller", "quadratic_test", "broken_test"]


@pytest.fixture(scope="module")
def synth():
    return synthetic_map()


@pytest.fixture(scope="module")
def reference(synth):
    return compare(synth, families=list(FAMILIES))


def assert_same(c, ref):
    assert list(c.families) == NAMES
    assert list(c.metrics.family) == list(ref.metrics.family)
    assert list(c.metrics.protocol) == list(ref.metrics.protocol)
    assert list(c.metrics.status) == list(ref.metrics.status)
    assert c.metrics.rms_pct.to_numpy() == pytest.approx(ref.metrics.rms_pct.to_numpy(), rel=1e-9, abs=1e-12,
                                                         nan_ok=True)
    assert list(c.sanity.check) == list(ref.sanity.check)
    assert [f["family"] for f in c.failures] == [f["family"] for f in ref.failures]
    assert set(c.curves) == set(NAMES)


def test_shared_comparison_equals_the_one_process_one_and_draws_each_family_figure(synth, reference, tmp_path):
    ex = make_executor(1)
    try:
        c = compare_shared(synth, families=list(FAMILIES), executor=ex, figure_folder=tmp_path, dpi=40)
    finally:
        ex.shutdown(wait=True)
    assert_same(c, reference)
    pids = {n: c.timings["families"][n]["pid"] for n in NAMES}
    # objects stay here; the worker takes the registry family while this process fits the objects
    assert pids["quadratic_test"] == pids["broken_test"] == os.getpid()
    assert pids["mueller"] != os.getpid()
    for n in NAMES:
        assert (tmp_path / family_figure_name(n)).stat().st_size > 3000
    assert c.settings["family_options"] == reference.settings["family_options"]


def test_a_dead_worker_leaves_its_families_to_this_process(synth, reference):
    ex = make_executor(1)
    try:
        with pytest.raises(BrokenProcessPool):
            ex.submit(os._exit, 1).result()
        c = compare_shared(synth, families=list(FAMILIES), executor=ex)
    finally:
        ex.shutdown(wait=True)
    assert_same(c, reference)
    assert {c.timings["families"][n]["pid"] for n in NAMES} == {os.getpid()}
