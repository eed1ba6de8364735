"""``# key: value`` metadata lines, shared by the canonical and the SAE formats.

Known keys (matched case-insensitively, written in this spelling) fill :class:`~jturbo.maps.MapMeta`:

============================  =====================================================================
``kind``                      ``compressor`` or ``turbine`` (required, or given by the caller)
``name``, ``source``          free text
``T_ref_K``, ``p_ref_Pa``     reference state of the correction (> 0; absent = not stated)
``impeller_tip_diameter_m``   compressor geometry (> 0); for turbines ``rotor_inlet_diameter_m``
``speed_rel_tol``             speed-line grouping tolerance, written only when not the default
============================  =====================================================================

Every other ``# key: value`` line becomes a note ``(key, value)`` in ``MapMeta.notes``, in file order;
a comment without a colon becomes the note ``("comment", text)``; an empty comment carries nothing.
The note ``surge_line`` of a compressor map is checked (see :mod:`jturbo.io.surge`) and kept last.
"""

from __future__ import annotations

from dataclasses import dataclass

from jturbo.errors import MapValidationError
from jturbo.io._parse import fmt, parse_number
from jturbo.io.columns import suggest
from jturbo.io.surge import SURGE_KEY, parse_surge_value
from jturbo.maps import DEFAULT_SPEED_REL_TOL, KINDS, MapMeta

COMMENT_KEY = "comment"
_TEXT_KEYS = ("kind", "name", "source")
#: numeric key -> (MapMeta field, unit for messages)
_NUMBER_KEYS = {
    "T_ref_K": ("T_ref_K", "K"),
    "p_ref_Pa": ("p_ref_Pa", "Pa"),
    "impeller_tip_diameter_m": ("diameter_m", "m"),
    "rotor_inlet_diameter_m": ("diameter_m", "m"),
    "speed_rel_tol": ("speed_rel_tol", "(relative)"),
}
DIAMETER_KEY = {"compressor": "impeller_tip_diameter_m", "turbine": "rotor_inlet_diameter_m"}
VERSION = "1"


@dataclass(frozen=True)
class MetaItem:
    line: int
    key: str
    value: str


def parse_comment(text: str) -> tuple[str, str] | None:
    """``"# key: value"`` -> ``(key, value)``; ``"# words"`` -> ``("comment", "words")``; ``"#"`` -> None."""
    body = text.strip()[1:].strip()
    if not body:
        return None
    if ":" in body:
        key, value = body.split(":", 1)
        if key.strip():
            return key.strip(), value.strip()
    return COMMENT_KEY, body


def known_keys(kind: str) -> dict[str, str]:
    """lower-case key -> spelling, for the keys that map to MapMeta fields for ``kind``."""
    keys = list(_TEXT_KEYS) + ["T_ref_K", "p_ref_Pa", DIAMETER_KEY[kind], "speed_rel_tol"]
    return {k.lower(): k for k in keys}


def _number(item: MetaItem, key: str, path, decimal: str = ".") -> float:
    unit = _NUMBER_KEYS[key][1]
    try:
        x = parse_number(item.value, path=path, line=item.line, decimal=decimal)
    except MapValidationError as e:
        why = (f"has value '{item.value}', not a number" if "not a number" in e.problem or "empty" in e.problem
               else e.problem)
        raise MapValidationError(f"metadata '{key}' {why}", path=path,
                                 line=item.line, expected=f"a positive number in {unit}") from None
    if x <= 0:
        raise MapValidationError(f"metadata '{key}' is {item.value}", path=path, line=item.line,
                                 expected=f"a positive number in {unit}")
    return x


def resolve_meta(items: list[MetaItem], *, path=None, kind=None, version_key: str,
                 foreign_version_keys: dict[str, str] = None, decimal: str = ".") -> tuple[str, dict]:
    """Turn the metadata items of a file into ``(kind, MapMeta keyword arguments)``.

    ``kind`` (optional) is the caller's; a file that states another kind is an error. ``decimal`` is
    the decimal mark of the file's data rows; numeric metadata values must use the same mark.
    ``foreign_version_keys`` maps another format's version key to that format's name (for a hint).
    """
    foreign_version_keys = foreign_version_keys or {}
    if kind is not None and kind not in KINDS:
        close = suggest(str(kind), KINDS)
        did = f"; did you mean '{close}'?" if close else ""
        raise MapValidationError(f"unknown kind '{kind}' requested{did}",
                                 path=path, expected="compressor or turbine")
    # pass 1: version and kind
    file_kind = None
    for it in items:
        low = it.key.lower()
        if low == version_key:
            if it.value != VERSION:
                raise MapValidationError(f"unsupported {version_key} version '{it.value}'", path=path,
                                         line=it.line, expected=f"'{version_key}: {VERSION}'")
        elif low in foreign_version_keys:
            raise MapValidationError(f"the file is marked '{it.key}', a {foreign_version_keys[low]} map",
                                     path=path, line=it.line,
                                     expected=f"format='{foreign_version_keys[low]}' for this file")
        elif low == "kind":
            if file_kind is not None:
                raise MapValidationError(f"second 'kind' line (the first is line {file_kind[1]})",
                                         path=path, line=it.line, expected="one '# kind:' line")
            value = it.value.strip().lower()
            if value not in KINDS:
                close = suggest(value, KINDS)
                raise MapValidationError(
                    f"unknown kind '{it.value}'" + (f"; did you mean '{close}'?" if close else ""),
                    path=path, line=it.line, expected="'compressor' or 'turbine'")
            file_kind = (value, it.line)
    if file_kind is None and kind is None:
        hint = ""
        for it in items:
            if suggest(it.key, ["kind"]) or it.value.strip().lower() in KINDS:
                hint = f"; line {it.line} '# {it.key}: {it.value}' looks like a misspelled kind line"
                break
        raise MapValidationError("the map's kind is not stated" + hint, path=path,
                                 expected="a metadata line '# kind: compressor' or '# kind: turbine' "
                                          "before the data, or the kind given by the caller (kind=, --kind)")
    if file_kind is not None and kind is not None and file_kind[0] != kind:
        raise MapValidationError(f"the file says kind '{file_kind[0]}' but a {kind} map was requested",
                                 path=path, line=file_kind[1], expected=f"kind '{kind}'")
    kind = kind if file_kind is None else file_kind[0]

    # pass 2: everything else
    known = known_keys(kind)
    seen: dict[str, int] = {}
    out: dict = {}
    notes: list[tuple[str, str]] = []
    surge: list[tuple[str, str]] = []
    for it in items:
        low = it.key.lower()
        if low == version_key or low == "kind":
            continue
        if low in known:
            key = known[low]
            if key in seen:
                raise MapValidationError(f"second '{key}' line (the first is line {seen[key]})", path=path,
                                         line=it.line, expected=f"one '# {key}:' line")
            seen[key] = it.line
            if key in ("name", "source"):
                out[key] = it.value
            else:
                out[_NUMBER_KEYS[key][0]] = _number(it, key, path, decimal)
        elif kind == "compressor" and it.key == SURGE_KEY:
            if surge:
                raise MapValidationError("second surge line", path=path, line=it.line,
                                         expected="one surge line")
            parse_surge_value(it.value, path=path, line=it.line)
            surge.append((it.key, it.value))
        else:
            notes.append((it.key, it.value))
    out["notes"] = tuple(notes + surge)
    return kind, out


def _check_text(what: str, text: str):
    if "\n" in text or "\r" in text:
        raise MapValidationError(f"{what} contains a line break, which a metadata line cannot hold",
                                 expected="text on one line")
    if text != text.strip():
        raise MapValidationError(f"{what} {text!r} has leading or trailing blanks, which a metadata line "
                                 "cannot keep", expected="text without surrounding blanks")


def meta_lines(meta: MapMeta, version_key: str, *, reserved=(), note_ok=None,
               include_surge: bool = True) -> list[str]:
    """The ``# key: value`` lines for ``meta`` (version first, then kind, known keys, notes).

    ``reserved`` are further note keys the format gives a meaning (case-insensitive); ``note_ok(key,
    value)`` may reject notes a format would misread. Notes that would not read back identically
    raise :class:`MapValidationError`.
    """
    lines = [f"# {version_key}: {VERSION}", f"# kind: {meta.kind}"]
    for key in ("name", "source"):
        v = getattr(meta, key)
        if v is not None:
            _check_text(key, v)
            lines.append(f"# {key}: {v}".rstrip())
    for key, value in (("T_ref_K", meta.T_ref_K), ("p_ref_Pa", meta.p_ref_Pa),
                       (DIAMETER_KEY[meta.kind], meta.diameter_m)):
        if value is not None:
            lines.append(f"# {key}: {fmt(value)}")
    if meta.speed_rel_tol != DEFAULT_SPEED_REL_TOL:
        lines.append(f"# speed_rel_tol: {fmt(meta.speed_rel_tol)}")
    taken = set(known_keys(meta.kind)) | {version_key, "jturbo-map", "jturbo-sae"}
    taken |= {r.lower() for r in reserved}
    for key, value in meta.notes:
        if key == SURGE_KEY and meta.kind == "compressor" and not include_surge:
            continue
        if not key or ":" in key or key != key.strip():
            raise MapValidationError(f"note key {key!r} cannot be written as '# key: value'",
                                     expected="a non-empty key without ':' or surrounding blanks")
        if key.lower() in taken:
            raise MapValidationError(f"note key '{key}' is reserved for the map's own metadata",
                                     expected="another key")
        _check_text(f"note '{key}'", key)
        _check_text(f"note '{key}' value", value)
        if note_ok is not None:
            note_ok(key, value)
        lines.append(f"# {key}: {value}".rstrip())
    return lines
