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
PDF_METADATA = {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}
PNG_METADATA = {"Software": None}


@contextmanager
def paper_style():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    import seaborn as sns

    with plt.rc_context(), sns.axes_style("whitegrid"):
        plt.rcdefaults()
        plt.rcParams.update(sns.axes_style("whitegrid"))
        plt.rcParams.update(RC)
        yield plt


def palette(n: int = 10):
    import seaborn as sns

    return sns.color_palette("deep", n)


def save(fig, out: Path, stem: str) -> list[Path]:
    import io

    import matplotlib.pyplot as plt

    from repro import runs

    paths = []
    for ext, metadata in (("png", PNG_METADATA), ("pdf", PDF_METADATA)):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, metadata=metadata, bbox_inches="tight")
        paths.append(runs.atomic_write_bytes(out / f"{stem}.{ext}", buf.getvalue()))
    plt.close(fig)
    return paths
