"""What ``search.run`` reports after each iteration (``Progress``) and its tqdm bar."""

from __future__ import annotations

from typing import NamedTuple


class Progress(NamedTuple):
    """What the ``progress`` callback of ``search.run`` receives after each iteration."""

    iteration: int  # 1-based
    iterations: int  # of the whole run
    best_value: float  # lowest F so far
    n_feasible: int  # new best feasible designs so far (history rows, events not counted)
    best_y_d: float | None  # Y_d [mm] of the best feasible design, None while there is none
    swap_acceptance: float | None = None  # pt: running mean of the swap acceptance
    coldest_value: float | None = None  # F of the coldest replica's current design (pt),
    # of the best current chain (chains, restarts); None for sa and cmaes


class Bar:
    """``progress=True``: a tqdm bar showing the best F, or the best Y_d once feasible,
    and where the method has them the coldest / best current chain's F and the swap rate."""

    def __init__(self, total: int, label: str, initial: int):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, desc=label, unit="it", dynamic_ncols=True)

    def __call__(self, p: Progress):
        self.bar.update(1)
        if p.best_y_d is not None:
            post = dict(best_Yd=f"{p.best_y_d:.1f} mm", feasible=p.n_feasible)
        else:
            post = dict(best_F=f"{p.best_value:.1f}", feasible=0)
        if p.coldest_value is not None:
            post["cold_F"] = f"{p.coldest_value:.1f}"
        if p.swap_acceptance is not None:
            post["swap"] = f"{p.swap_acceptance:.2f}"
        self.bar.set_postfix(post)

    def close(self):
        self.bar.close()


def callback(progress, total: int, label: str, initial: int):
    """The per-iteration reporter of ``search.run``'s ``progress`` argument (None: silent)."""
    if progress is True:
        return Bar(total, label, initial)
    return progress or None
