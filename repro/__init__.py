"""repro: reproduction suite for Chen et al., "Deep Multi-agent Reinforcement Learning for Highway
On-Ramp Merging in Mixed Traffic" (IEEE T-ITS 2023)."""

__version__ = "0.1.0"
