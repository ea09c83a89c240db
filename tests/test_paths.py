"""Where the run cache is: --data-dir, then $REPRO_DATA_DIR, then the checkout's data/; never the working
directory's."""

from pathlib import Path

import pytest

from repro import paths
from repro.experiments.specs import default_data_dir

ROOT = Path(__file__).resolve().parents[1]


def test_the_checkout_is_the_tree_holding_the_package():
    assert paths.checkout() == ROOT


def test_data_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the working directory plays no part
    monkeypatch.delenv(paths.ENV_DATA_DIR, raising=False)
    assert paths.data_dir() == ROOT / "data" == default_data_dir("full")
    assert default_data_dir("smoke") == ROOT / "runs" / "smoke"
    assert paths.local("paper_figures") == ROOT / "paper_figures"
    monkeypatch.setenv(paths.ENV_DATA_DIR, str(tmp_path / "env"))
    assert paths.data_dir() == tmp_path / "env" == default_data_dir("full")
    assert paths.data_dir(tmp_path / "given") == tmp_path / "given"


def test_an_installed_copy_has_no_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(paths.ENV_DATA_DIR, raising=False)
    monkeypatch.setattr(paths, "checkout", lambda: None)
    with pytest.raises(paths.NoDataError, match="not running from a checkout .* --data-dir DIR or set REPRO_DATA_DIR"):
        paths.data_dir()
    assert paths.local("paper_figures") == Path("paper_figures")  # outputs go to the working directory
    assert paths.data_dir("x") == Path("x")


def test_a_cache_must_exist_and_hold_runs(tmp_path):
    with pytest.raises(paths.NoDataError, match=f"no data directory {tmp_path / 'absent'}"):
        paths.cached_data_dir(tmp_path / "absent")
    with pytest.raises(paths.NoDataError, match=f"{tmp_path} holds no run cache"):
        paths.cached_data_dir(tmp_path)
    (tmp_path / "runs").mkdir()
    assert paths.cached_data_dir(tmp_path) == tmp_path
