"""The notebooks in notebooks/ run top to bottom without error.

Each notebook is executed with nbclient in a fresh kernel of the running Python (a kernel spec written
for ``sys.executable``, so another ``python3`` kernel on the Jupyter path cannot be picked up), with the
repository root as working directory. Each takes a few seconds (they only read the run cache and
simulate a handful of episodes), so they are in the default suite.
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
    assert {"01_learned_policy.ipynb", "02_safety_supervisor.ipynb", "03_supervised_policy_collapse.ipynb"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_manager_factory):
    nb = nbformat.read(path, as_version=4)
    # committed without outputs, so that diffs stay readable and no stale results are shipped
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in nb.cells if c.cell_type == "code"), \
        f"{path.name} was saved with outputs; clear them before committing"
    client = nbclient.NotebookClient(nb, km=kernel_manager_factory(), timeout=300, kernel_name=KERNEL,
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()  # raises CellExecutionError (with the cell and traceback) on the first failing cell
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
