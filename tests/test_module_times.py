"""tests/module_times.txt (the heaviest-first module order of the suite) and tools/module_times.py."""

from __future__ import annotations

import importlib.util

from testpaths import REPO, module_times


def _tool():
    spec = importlib.util.spec_from_file_location("module_times_tool", REPO / "tools" / "module_times.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_listed_module_exists_and_the_list_is_heaviest_first():
    times = module_times()
    assert len(times) > 20
    missing = [p for p in times if not (REPO / p).is_file()]
    assert not missing, f"tests/module_times.txt names modules that do not exist (refresh it): {missing}"
    assert list(times.values()) == sorted(times.values(), reverse=True)


def test_the_tool_sums_call_setup_and_teardown_per_module(tmp_path):
    log = "\n".join([
        "============================= slowest durations ==============================",
        "12.50s call     tests/a/test_x.py::test_one[p]",
        "3.00s setup    tests/a/test_x.py::test_one[p]",
        "7.25s call     tests/test_y.py::test_two",
        "0.50s teardown tests/a/test_x.py::test_three",
        "1.00s call     tests/test_z.py::test_small",
        "1 passed in 30.0s",
    ])
    tool = _tool()
    assert tool.module_times(log) == {"tests/a/test_x.py": 16.0, "tests/test_y.py": 7.25, "tests/test_z.py": 1.0}
    (tmp_path / "run.log").write_text(log)
    out = tmp_path / "times.txt"
    assert tool.main([str(tmp_path / "run.log"), "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].startswith("#") and [line.split() for line in lines[1:]] == [
        ["16.0", "tests/a/test_x.py"], ["7.2", "tests/test_y.py"]]  # below MIN_SECONDS left out
    (tmp_path / "empty.log").write_text("no durations\n")
    assert tool.main([str(tmp_path / "empty.log"), "--out", str(out)]) == 2
