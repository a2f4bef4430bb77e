"""``sitl sweep``: many seeds of a scenario in parallel, the paper's failure modes, figures.

Modules: ``aggregate`` (per-run results, classification, aggregates; pure), ``runner`` (one
seed through ``sitl run``'s launcher), ``figures`` (paper Figs. 2-5), ``cli``
(``add_sweep_parser``).
"""

from harness.study.cli import add_sweep_parser

__all__ = ["add_sweep_parser"]
