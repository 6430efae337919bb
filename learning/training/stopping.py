"""The stopping rule: stop a run once its greedy probe has plateaued.

The probe (learning.training.loop.greedy_eval, every eval_every iterations on the fixed ICs)
gives the capture rate and the mean time-to-capture of the captured; its *score* is the mean
time-to-capture with an uncaptured episode counted at the horizon, cap * ttc + (1 - cap) * H:
one number, lower is better, that falls both when more episodes are captured and when they are
captured sooner. A probe *improves* when its score is below the best score before it by more
than `tolerance` seconds. The run has plateaued once `patience` probes in a row have not
improved; it stops there (learning.training.loop). Probes that caught nothing before the first
one that caught something do not count: a run still at the horizon has not begun to learn (the
main job's teachers against the MARL evader catch nothing for their first 30-50 iterations,
and patience 2 or 3 stopped them there, benchmarks/plateau.py). With the rule on, every
evaluated row carries its `eval_score` and `plateau` (the probes since the last improvement);
`converged` reads the rule back from any history with probes (the claims' convergence flags).

Why a censored mean and an absolute tolerance: the capture rate saturates at 1 long before the
times stop falling, and the times alone ignore misses; a relative tolerance would let a slow
policy (large score) stop on a larger absolute change than a fast one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.checks import check_int, check_number


def score(row: dict, horizon: float) -> float:
    """The probe's score of a history row (nan where the row has no probe)."""
    cap, ttc = row.get("eval_capture_rate"), row.get("eval_mean_ttc")
    if cap is None or not math.isfinite(cap):
        return math.nan
    return horizon if cap == 0 else cap * ttc + (1 - cap) * horizon


@dataclass(frozen=True)
class Plateau:
    patience: int = 0  # probes in a row without improvement before stopping; 0: never stop
    tolerance: float = 0.05  # [s] of eval_score that counts as an improvement

    def __post_init__(self) -> None:
        check_int("Plateau", "patience", self.patience, 0)
        check_number("Plateau", "tolerance", self.tolerance, 0.0, 1e6)

    def since(self, history: list[dict], horizon: float) -> int:
        """Probes since the last improvement over the rows with a probe (0 right after one).
        The best score moves only on an improvement, so a slow creep that adds up to more
        than the tolerance counts as one."""
        best, since = math.inf, 0
        for row in history:
            s = score(row, horizon)
            if not math.isfinite(s) or (best == math.inf and s >= horizon):
                continue  # no probe, or nothing caught yet
            if s < best - self.tolerance:
                best, since = s, 0
            else:
                since += 1
        return since

    def reached(self, history: list[dict], horizon: float) -> bool:
        return self.patience > 0 and self.since(history, horizon) >= self.patience


def converged(history: list[dict], horizon: float, patience: int, tolerance: float = 0.05) -> bool:
    """Whether a run's history ends on a plateau of the rule with these parameters."""
    return Plateau(patience, tolerance).reached(history, horizon)
