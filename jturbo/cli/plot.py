"""``jturbo plot [PATH] --out FILE.png [--force]``: draw the map with :func:`jturbo.plot.plot_map`."""

from __future__ import annotations

import math
from pathlib import Path

from jturbo.cli._common import add_input_arguments, add_output_arguments, load, prepare_output, warn_all
from jturbo.errors import JturboError
from jturbo.io import atomic_output


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="plot a map to an image file",
        description="Plot a compressor or turbine map (speed lines, efficiency islands) to FILE; the "
                    "format follows the extension (.png, .pdf, .svg, ...). FILE is never replaced "
                    "without --force.")
    add_input_arguments(p)
    add_output_arguments(p, "image file")
    p.add_argument("--dpi", type=float, default=150.0,
                   help=f"resolution of raster images in dots per inch, {DPI_RANGE[0]:g} to {DPI_RANGE[1]:g} "
                        "(default 150)")
    p.set_defaults(handler=run)


#: accepted ``--dpi`` values: below 10 the 8 x 6 inch figure has no room for its text; 1200 dpi already
#: gives a 9600 x 7200 pixel image (~200 MB of RGBA while drawing)
DPI_RANGE = (10.0, 1200.0)


def check_dpi(dpi: float) -> float:
    """``dpi`` if it is a finite number in :data:`DPI_RANGE`, else a :class:`JturboError` saying so."""
    lo, hi = DPI_RANGE
    if not (math.isfinite(dpi) and lo <= dpi <= hi):
        raise JturboError(f"--dpi {dpi:g} is out of range: give a resolution from {lo:g} to {hi:g} dots per inch")
    return dpi


def check_image_path(out: Path, supported) -> str:
    """The image format of ``out`` from its extension; a :class:`JturboError` naming the problem when
    ``out`` is an existing folder or has no (or an unsupported) extension."""
    formats = ", ".join("." + e for e in sorted(supported))
    if out.is_dir():
        raise JturboError(f"--out {out} is a folder: name an image file inside it, e.g. {out / 'map.png'}")
    ext = out.suffix.lower().lstrip(".")
    if not ext:
        raise JturboError(f"--out {out} has no file extension: name an image file such as {out}.png "
                          f"(formats: {formats})")
    if ext not in supported:
        raise JturboError(f"cannot write an image as '{out.suffix}' (--out {out}; expected one of: {formats})")
    return ext


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")  # files only: never open a window
    import matplotlib.pyplot as plt

    from jturbo.plot import plot_map

    dpi = check_dpi(args.dpi)
    out = Path(args.out)
    supported = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    ext = check_image_path(out, supported)
    out = prepare_output(args)
    m, _ = load(args)
    warn_all(m)
    drawn = plot_map(m, ax=None)  # an Axes (compressor) or a tuple of Axes (turbine: flow, efficiency)
    fig = (drawn[0] if isinstance(drawn, (tuple, list)) else drawn).figure
    try:
        with atomic_output(out, overwrite=args.force) as tmp:
            fig.savefig(tmp, format=ext, dpi=dpi)
    finally:
        plt.close(fig)
    print(f"wrote {out}")
    return 0
