"""The house style: seaborn's whitegrid style and deep palette, kept as constants (no seaborn import per figure)."""

import subprocess
import sys

import seaborn as sns

from repro.figures import style


def test_the_constants_are_seaborns():
    theirs = dict(sns.axes_style("whitegrid"))
    assert theirs.pop("image.cmap") == "rocket"  # seaborn's colormap, left out: no figure draws an image
    assert style.WHITEGRID == theirs
    assert style.palette() == [tuple(c) for c in sns.color_palette("deep", 10)]
    assert style.palette(3) == style.palette()[:3]


def test_a_figure_does_not_import_seaborn(tmp_path):
    code = ("import sys; from repro import figures; figures.figure(3, out=sys.argv[1]); "
            "print('seaborn' in sys.modules, 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
