"""The run config of ``idm-mobil`` (torch-free, as every config of repro: its field docstrings are the help of
``repro train --algo idm-mobil``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from repro.algos.config import RunConfig
from repro.task import as_float, check


@dataclass
class IDMMOBILConfig(RunConfig):
    ALGO: ClassVar[str] = "idm-mobil"

    algo: str = "idm-mobil"
    """Algorithm: idm-mobil (IDM + MOBIL driving the CAVs through the meta-actions; nothing is learned)."""
    reward: str = "global"
    """Reward reported as the env's training reward (the metrics use the global reward either way)."""
    lanes: int = 1
    """Through lanes: 1 (the paper's main scenario) or 2 (paper §V-G)."""
    accel_threshold: float = 0.5
    """IDM acceleration (m/s^2) above which a CAV takes FASTER, below minus which SLOWER (else IDLE)."""

    def __post_init__(self):
        super().__post_init__()
        self.accel_threshold = as_float("accel_threshold", self.accel_threshold)
        check(self.accel_threshold > 0, f"accel_threshold must be > 0, got {self.accel_threshold}")
