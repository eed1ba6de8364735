"""Issue 18 item 14: ``plot --dpi`` out of range and ``plot --out DIR`` end in one clear line with exit 2
(they gave tracebacks / "cannot write an image as 'pl'"); an unknown Python option of ``jturbo.fit``
(``max_stepz``) raises a :class:`~jturbo.errors.JturboError` naming it and the valid options (it raised
a raw ``TypeError``)."""

from __future__ import annotations

import pytest

import jturbo
from jturbo.cli import main
from jturbo.errors import JturboError
from testpaths import CANONICAL

GT35V = CANONICAL / "gt35v_compressor.csv"
TURBINE = CANONICAL / "turbotools_fixed_turbine.csv"


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("dpi", ["0", "-5", "20000", "nan", "9.99", "1200.5"])
def test_plot_dpi_out_of_range_is_one_line_exit_2(capsys, tmp_path, dpi):
    out = tmp_path / "map.png"
    code, stdout, err = _run(capsys, "plot", GT35V, "--out", out, "--dpi", dpi)
    assert code == 2 and not stdout
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("jturbo: error: --dpi") and "10 to 1200" in err
    assert not out.exists()


def test_plot_dpi_at_the_bounds_is_accepted(capsys, tmp_path):
    out = tmp_path / "map.png"
    code, stdout, err = _run(capsys, "plot", GT35V, "--out", out, "--dpi", "10")
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_out_naming_a_folder_says_so(capsys, tmp_path):
    folder = tmp_path / "pl"
    folder.mkdir()
    code, stdout, err = _run(capsys, "plot", GT35V, "--out", folder)
    assert code == 2 and err.count("\n") == 1
    assert "is a folder" in err and "map.png" in err and "'pl'" not in err
    assert list(folder.iterdir()) == []


def test_plot_out_without_extension_says_so(capsys, tmp_path):
    code, stdout, err = _run(capsys, "plot", GT35V, "--out", tmp_path / "picture")
    assert code == 2 and err.count("\n") == 1 and "no file extension" in err and ".png" in err


@pytest.mark.parametrize("path, family, option, closest", [
    (GT35V, "canova", "max_stepz", "max_steps"),
    (GT35V, "zslm", "max_stepz", "max_steps"),
    (GT35V, "mls", "fit_radius", "fit_radii"),
    (TURBINE, "canova_turbine", "vane_modle", "vane_model"),
])
def test_unknown_python_option_names_it_and_the_valid_ones(path, family, option, closest):
    with pytest.raises(JturboError) as e:
        jturbo.fit(path, family=family, **{option: 5})
    msg = str(e.value)
    assert f"'{option}'" in msg and f"did you mean '{closest}'" in msg and family in msg
    assert "family options:" in msg and "fit options:" in msg
    assert not isinstance(e.value, TypeError)


def test_valid_fit_options_still_pass():
    fit = jturbo.fit(GT35V, family="jensen_kristensen", max_steps=5, rtol=1e-8)
    assert fit.family.name == "jensen_kristensen"
