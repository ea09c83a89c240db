"""Fixed rendering settings so the same cache gives byte-identical PNG and PDF files."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

MODE_TITLES = {"easy": "Easy", "medium": "Medium", "hard": "Hard"}
# the authors' plot script (reference-code.md §7.8): figsize 20x4 for 1x3, fonts 15/18/18, lw 2, alpha 0.3
RC = {
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.hashsalt": "repro",
    "svg.fonttype": "none",
    "font.family": "DejaVu Sans",
    "axes.labelsize": 18,
    "axes.titlesize": 18,
    "xtick.labelsize": 18,
    "ytick.labelsize": 18,
    "legend.fontsize": 15,
    "lines.linewidth": 2,
    "figure.dpi": 100,
    "savefig.dpi": 100,
    "path.simplify": False,
}
# seaborn 0.13's axes_style("whitegrid") and color_palette("deep") as constants (tests/figures pins them to
# seaborn's): importing seaborn (scipy.stats) would cost about a second of every figure's time.  Without its
# "image.cmap" (seaborn's own "rocket" colormap, registered by the import; no figure draws an image)
WHITEGRID = {
    "figure.facecolor": "white", "axes.labelcolor": ".15", "xtick.direction": "out", "ytick.direction": "out",
    "xtick.color": ".15", "ytick.color": ".15", "axes.axisbelow": True, "grid.linestyle": "-", "text.color": ".15",
    "font.family": ["sans-serif"], "font.sans-serif": ["Arial", "DejaVu Sans", "Liberation Sans", "Bitstream Vera Sans",
                                                       "sans-serif"],
    "lines.solid_capstyle": "round", "patch.edgecolor": "w", "patch.force_edgecolor": True, "xtick.top": False,
    "ytick.right": False, "axes.grid": True, "axes.facecolor": "white", "axes.edgecolor": ".8", "grid.color": ".8",
    "axes.spines.left": True, "axes.spines.bottom": True, "axes.spines.right": True, "axes.spines.top": True,
    "xtick.bottom": False, "ytick.left": False,
}
DEEP = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd")
PDF_METADATA = {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}
PNG_METADATA = {"Software": None}


@contextmanager
def paper_style():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    with plt.rc_context():
        plt.rcdefaults()
        plt.rcParams.update(WHITEGRID)
        plt.rcParams.update(RC)
        yield plt


def palette(n: int = 10) -> list[tuple[float, float, float]]:
    """The first ``n`` colours of seaborn's "deep" palette (RGB in [0, 1])."""
    return [tuple(int(c[i:i + 2], 16) / 255 for i in (1, 3, 5)) for c in DEEP[:n]]


FORMATS = (("png", PNG_METADATA), ("pdf", PDF_METADATA))


def save(fig, out: Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``out/stem.png`` and ``.pdf`` (tight bounding box), the PDF in a forked child on the
    second core while this process writes the PNG (:mod:`repro.figures.overlap`): each file's bytes are those of
    writing it alone, in about the time of the slower one."""
    import matplotlib.pyplot as plt

    from repro.figures.overlap import in_child

    try:
        wait_pdf = in_child(write_format, fig, out, stem, "pdf")
        try:
            png = write_format(fig, out, stem, "png")
        finally:
            pdf = wait_pdf()  # also when the PNG failed: the child is never left behind
    finally:
        plt.close(fig)
    return [png, pdf]


def write_format(fig, out: Path, stem: str, ext: str) -> Path:
    """``out/stem.ext`` (a format of :data:`FORMATS`), written atomically."""
    import io

    from repro import runs

    buf = io.BytesIO()
    fig.savefig(buf, format=ext, metadata=dict(FORMATS)[ext], bbox_inches="tight")
    return runs.atomic_write_bytes(out / f"{stem}.{ext}", buf.getvalue())
