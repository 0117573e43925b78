"""The paper's own: its localization method (Eqs. 5–13, :mod:`~ftlog.paper.method`), its
printed tables (:mod:`~ftlog.paper.tables`), its simulated experiments
(:mod:`~ftlog.paper.experiments`) and ``ftlog reproduce paper``
(:mod:`~ftlog.paper.reproduce`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.paper.experiments import simulate_paper
    from ftlog.paper.method import PAIRS, localize_paper, spread_stride
    from ftlog.paper.reproduce import reproduce_paper

__all__ = ["PAIRS", "localize_paper", "reproduce_paper", "simulate_paper", "spread_stride"]

__getattr__, __dir__ = attach(
    __name__,
    {
        "experiments": "simulate_paper",
        "method": "PAIRS localize_paper spread_stride",
        "reproduce": "reproduce_paper",
    },
)
