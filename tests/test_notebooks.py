"""The notebooks in notebooks/ run top to bottom without error.

Each notebook is executed with nbclient in a fresh kernel of the running Python (a kernel spec written
for ``sys.executable``, so another ``python3`` kernel on the Jupyter path cannot be picked up), with the
repository root as working directory, from a copy with its outputs cleared. Each takes seconds to tens of
seconds (they only read the run cache, simulate a handful of episodes and, notebook 01, render one GIF),
so they are in the default suite.

A notebook is committed executed, so a reader sees its outputs and plots (docs/notebooks.md): it must carry
the outputs of one clean top-to-bottom run (execution counts 1, 2, ... in cell order, no error), so no
outputs of a partial or out-of-order session are shipped, and stay small enough to review and clone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
KERNEL = "repro-notebook-test"
MAX_NOTEBOOK_BYTES = 3_000_000  # an executed notebook with its figures (and notebook 01's GIF)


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
