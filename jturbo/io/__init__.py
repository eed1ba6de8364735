"""Map readers and writers — the only part of jturbo that reads or writes map files.

Formats (documented in ``docs/formats.md`` and the module docstrings):

- ``"canonical"`` (:mod:`jturbo.io.canonical`): ``# key: value`` metadata, one CSV header, one row per point.
- ``"sae"`` (:mod:`jturbo.io.sae`): whitespace-separated text map of 1-D engine codes, ``#`` header lines,
  rows grouped by speed line, optional trailing surge-line block.

:func:`read_map` chooses the format from the content, then the extension (:func:`detect_format`);
:func:`write_map` from the extension; ``format=`` overrides both. Every malformed file raises
:class:`jturbo.errors.MapValidationError` naming the file, line, data row and column.
"""

from __future__ import annotations

from pathlib import Path

from jturbo.errors import JturboError
from jturbo.io import canonical, sae
from jturbo.io._parse import read_text
from jturbo.io.atomic import OutputExistsError, atomic_output, atomic_write_text, check_output_path
from jturbo.io.canonical import format_canonical, parse_canonical, read_canonical, write_canonical
from jturbo.io.sae import format_sae, parse_sae, read_sae, sae_point_order, write_sae
from jturbo.io.surge import surge_line, with_surge_line
from jturbo.io.gasturb import format_gasturb, parse_gasturb, read_gasturb, write_gasturb
from jturbo.io.importer import import_map
from jturbo.io.npss import parse_npss, read_npss

FORMATS = ("canonical", "sae")
EXTENSIONS = {".csv": "canonical", ".txt": "sae", ".sae": "sae", ".map": "sae", ".dat": "sae"}
_PARSE = {"canonical": parse_canonical, "sae": parse_sae}
_FORMAT = {"canonical": format_canonical, "sae": format_sae}


def _check_format(format: str) -> str:
    f = str(format).lower()
    if f not in FORMATS:
        raise JturboError(f"unknown map format '{format}' (expected one of: {', '.join(FORMATS)})")
    return f


def _from_extension(path) -> str | None:
    return EXTENSIONS.get(Path(path).suffix.lower())


def detect_format(path, text: str | None = None) -> str:
    """The format of the map file ``path`` (its ``text`` if already read).

    Content first: a first line ``# jturbo-map`` -> canonical, ``# jturbo-sae`` -> sae. Then the
    extension (``.csv`` -> canonical; ``.txt``, ``.sae``, ``.map``, ``.dat`` -> sae). Otherwise the
    first data line decides: commas -> canonical, blanks -> sae.
    """
    if text is None:
        text = read_text(path)
    lines = [s.strip() for s in text.splitlines() if s.strip()]
    if lines:
        head = lines[0].replace(" ", "").lower()
        if head.startswith("#jturbo-map"):
            return "canonical"
        if head.startswith("#jturbo-sae"):
            return "sae"
    by_ext = _from_extension(path)
    if by_ext:
        return by_ext
    data = next((s for s in lines if not s.startswith("#")), "")
    return "canonical" if "," in data else "sae"


def read_map(path, format: str | None = None, kind: str | None = None):
    """Read a compressor or turbine map file.

    Args:
        path: the file.
        format: ``"canonical"`` or ``"sae"``; ``None`` = :func:`detect_format`.
        kind: ``"compressor"`` or ``"turbine"`` for files that do not state it (must agree otherwise).

    Returns a validated :class:`~jturbo.maps.CompressorMap` or :class:`~jturbo.maps.TurbineMap`;
    warnings (e.g. reference conditions absent) are in its ``.warnings``.
    Raises :class:`~jturbo.errors.MapValidationError` for a malformed file, ``FileNotFoundError`` etc.
    """
    text = read_text(path)
    fmt = detect_format(path, text) if format is None else _check_format(format)
    return _PARSE[fmt](text, path=path, kind=kind)


def write_map(m, path, format: str | None = None, *, overwrite: bool = False) -> Path:
    """Write map ``m`` to ``path`` atomically (temporary file in the same folder, then ``os.replace``).

    ``format`` defaults to the extension's (see :data:`EXTENSIONS`). An existing file is only replaced
    with ``overwrite=True`` (else :class:`~jturbo.io.atomic.OutputExistsError`). Returns ``Path(path)``.
    """
    if format is None:
        fmt = _from_extension(path)
        if fmt is None:
            raise JturboError(f"cannot tell the map format from the name '{path}' "
                              f"(use .csv for canonical, .txt/.sae/.map for sae, or pass format=)")
    else:
        fmt = _check_format(format)
    check_output_path(path, overwrite=overwrite)
    return atomic_write_text(path, _FORMAT[fmt](m), overwrite=overwrite)


__all__ = [
    "FORMATS",
    "EXTENSIONS",
    "OutputExistsError",
    "atomic_output",
    "atomic_write_text",
    "canonical",
    "check_output_path",
    "detect_format",
    "format_canonical",
    "format_sae",
    "parse_canonical",
    "parse_sae",
    "read_canonical",
    "read_map",
    "read_sae",
    "sae",
    "sae_point_order",
    "surge_line",
    "with_surge_line",
    "write_canonical",
    "write_map",
    "write_sae",
    # foreign maps (jturbo.io.importer, .gasturb, .npss)
    "format_gasturb",
    "import_map",
    "parse_gasturb",
    "parse_npss",
    "read_gasturb",
    "read_npss",
    "write_gasturb",
]
