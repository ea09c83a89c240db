"""The notebooks in notebooks/ run top to bottom without error.

Each notebook is executed with nbclient in a fresh kernel of the running Python (a kernel spec written
for ``sys.executable``, so another ``python3`` kernel on the Jupyter path cannot be picked up), with the
repository root as working directory, from a copy with its outputs cleared. Each takes seconds to tens of
seconds (they only read the run cache, simulate a handful of episodes and, notebook 01, render one GIF),
so they are in the default suite.

A notebook is committed executed, so a reader sees its outputs and plots (docs/notebooks.md): it must carry
the outputs of one clean top-to-bottom run (execution counts 1, 2, ... in cell order, no error), so no
outputs of a partial or out-of-order session are shipped, no wall-clock timestamps in the cells' metadata, and
stay small enough to review and clone; and every
code cell that draws (pyplot, a plotting method, ``display`` of a figure, or a function of the notebook that
does) must carry its image, committed and when run here (a notebook executed with a non-interactive backend,
``MPLBACKEND=Agg``, runs without error and shows no plot: the notebooks select the inline backend themselves).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
KERNEL = "repro-notebook-test"
MAX_NOTEBOOK_BYTES = 3_000_000  # an executed notebook with its figures (and notebook 01's GIF)
# what draws: a method of a figure, axes or data frame that plots, or any pyplot call but these
PLOT_METHODS = {"plot", "savefig", "imshow", "bar", "barh", "scatter", "hist", "stackplot", "fill_between",
                "pcolormesh", "contour", "contourf", "matshow", "errorbar", "heatmap"}
PYPLOT_NOT_DRAWING = {"close", "get_cmap", "rc", "rc_context", "rcdefaults", "ioff", "ion", "switch_backend"}


def _source(cell) -> str:
    """A code cell's Python: IPython magics and shell lines left out."""
    return "\n".join("" if line.lstrip().startswith(("%", "!")) else line for line in cell.source.splitlines())


def _draws(node, drawers: set[str]) -> bool:
    for call in (n for n in ast.walk(node) if isinstance(n, ast.Call)):
        f = call.func
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "plt" and \
                f.attr not in PYPLOT_NOT_DRAWING:
            return True
        if isinstance(f, ast.Attribute) and f.attr in PLOT_METHODS:
            return True
        if isinstance(f, ast.Name) and (f.id in drawers or f.id == "display" and any(
                isinstance(a, ast.Name) and "fig" in a.id for a in call.args)):
            return True
    return False


def drawing_cells(nb) -> list[int]:
    """Indices (among the code cells) of the cells that draw: their own statements call pyplot, a plotting
    method or ``display(fig...)``, or a function defined in the notebook (so far) that does."""
    drawers: set[str] = set()
    out = []
    for i, cell in enumerate(c for c in nb.cells if c.cell_type == "code"):
        tree = ast.parse(_source(cell))
        for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)):
            if _draws(fn, drawers):
                drawers.add(fn.name)
        top = [n for n in tree.body if not isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)]
        if any(_draws(n, drawers) for n in top):
            out.append(i)
    return out


def cells_without_image(nb) -> list[int]:
    """The drawing cells (:func:`drawing_cells`) with no image among their outputs."""
    code = [c for c in nb.cells if c.cell_type == "code"]
    return [i for i in drawing_cells(nb) if not any(
        mime.startswith("image/") for o in code[i].outputs for mime in o.get("data", {}))]


@pytest.fixture(scope="module")
def kernel_manager_factory(tmp_path_factory):
    from ipykernel.kernelspec import write_kernel_spec
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    kernels = tmp_path_factory.mktemp("kernels")
    write_kernel_spec(kernels / KERNEL)  # argv = [sys.executable, "-m", "ipykernel_launcher", ...]
    specs = KernelSpecManager(kernel_dirs=[str(kernels)], ensure_native_kernel=False)

    def make():
        return KernelManager(kernel_name=KERNEL, kernel_spec_manager=specs)

    return make


def test_notebooks_exist():
    names = {p.name for p in NOTEBOOKS}
    assert {"01_learned_policy.ipynb", "02_safety_supervisor.ipynb", "03_supervised_policy_collapse.ipynb",
            "04_what_the_policy_attends_to.ipynb"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_state(path):
    assert path.stat().st_size < MAX_NOTEBOOK_BYTES, f"{path.name}: {path.stat().st_size} bytes"
    code = [c for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]
    counts = [c.get("execution_count") for c in code]
    assert counts == list(range(1, len(code) + 1)), \
        f"{path.name}: execution counts {counts}; commit it executed top to bottom in a fresh kernel"
    assert not [o for c in code for o in c.outputs if o.output_type == "error"], f"{path.name} was saved with an error"
    nb = nbformat.read(path, as_version=4)
    timed = [i for i, c in enumerate(code) if "execution" in c.metadata]
    assert not timed, f"{path.name}: code cells {timed} carry their execution timestamps (record_timing=False)"
    assert drawing_cells(nb), f"{path.name}: no cell draws (the check below would hold vacuously)"
    assert cells_without_image(nb) == [], f"{path.name}: code cells (0-based) that draw but were committed without " \
                                          "their image; execute it with the inline backend"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_manager_factory):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:  # run from scratch, whatever outputs were committed
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    client = nbclient.NotebookClient(nb, km=kernel_manager_factory(), timeout=300, kernel_name=KERNEL,
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()  # raises CellExecutionError (with the cell and traceback) on the first failing cell
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    assert cells_without_image(nb) == [], f"{path.name}: code cells (0-based) that draw but showed no image"


def test_a_drawing_cell_without_its_image_is_caught():
    """The check fails on a notebook committed as notebook 03 was (its 4-panel plot missing: executed with
    MPLBACKEND=Agg), and on a plotting function called in a later cell."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import matplotlib.pyplot as plt\nplt.rcParams.update({})"),
                nbformat.v4.new_code_cell("fig, axes = plt.subplots(1, 4)\nplt.show()"),
                nbformat.v4.new_code_cell("def curves(ax):\n    ax.plot([0, 1])"),
                nbformat.v4.new_code_cell("%matplotlib inline\ncurves(axes[0])\nx = 1"),
                nbformat.v4.new_code_cell("print(x)")]
    assert drawing_cells(nb) == [1, 3]
    assert cells_without_image(nb) == [1, 3]
    image = {"image/png": "iVBORw0KGgo=", "text/plain": "<Figure>"}
    nb.cells[1].outputs = [nbformat.v4.new_output("display_data", image)]
    assert cells_without_image(nb) == [3]
