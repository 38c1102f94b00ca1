"""Text tables of run histories and designs: one column-table formatter
(``format_table``) and the layouts built on it (Tab. 3 of a ``search.run`` history,
Tab. 4 of a design; ``ROBUST_COLUMNS`` for Tabs. 5 and 6)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np


class Column(NamedTuple):
    """One column: its header, width, format spec and how to read a row (a row key or
    a function of the row); ``sep`` goes before it, ``align`` is ``>`` or ``<``."""

    header: str
    width: int
    fmt: str
    value: str | Callable[[dict], Any]
    sep: str = " "
    align: str = ">"


MISSING = "-"  #: what a cell shows for a missing (or None / non-finite) value


def _cell(col: Column, row: dict) -> str:
    try:
        v = col.value(row) if callable(col.value) else row[col.value]
    except (KeyError, TypeError):
        v = None
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        text = MISSING
    else:
        try:
            text = format(v, col.fmt)
        except (TypeError, ValueError):
            text = str(v)
    return f"{text:{col.align}{col.width}}"


def format_table(
    title: str, columns: list, rows: list, *, empty: str = "(none)", event_key: str = "event"
) -> str:
    """``title``, a header line and one line per row (dicts), ``empty`` indented when
    there are none.  A missing cell shows ``MISSING``; a row with ``event_key`` (e.g. an
    incumbent dropped at a floor renewal, ``search.run``) shows its first column, then
    the event's text, in place of the other cells."""
    lines = [title, "".join((c.sep if i else "") + f"{c.header:{c.align}{c.width}}"
                            for i, c in enumerate(columns))]  # fmt: skip
    for r in rows:
        if r.get(event_key):
            lines.append(_cell(columns[0], r) + "  " + str(r[event_key]))
            continue
        lines.append("".join((c.sep if i else "") + _cell(c, r) for i, c in enumerate(columns)))
    if not rows:
        lines.append(f"  {empty}")
    return "\n".join(lines)


#: the Tab. 3 columns of a deterministic history (Y_d, X_d, Z_h [mm], R_d [deg], N_s)
HISTORY_COLUMNS = [
    Column("Run", 5, "d", "iteration"),
    Column("Y_d", 8, ".1f", "y_d"),
    Column("X_d", 8, ".1f", "x_d"),
    Column("R_d", 7, ".1f", "r_d"),
    Column("Z_h", 7, ".1f", "z_h"),
    Column("N_s", 4, "d", "n_s"),
    Column("Feasibility", 0, "s", lambda r: "Feasible", sep="  ", align="<"),
]

#: the Tabs. 5 and 6 columns of a robust history (μ and σ of Y_d, 3σ of X_d and R_d),
#: for ``format_table(title, ROBUST_COLUMNS, history, empty=...)``
ROBUST_COLUMNS = [
    Column("Run", 5, "d", "iteration"),
    Column("mu_Yd", 8, ".1f", "y_d"),
    Column("sig_Yd", 7, ".2f", "sigma_y_d"),
    Column("mu_Xd", 8, ".1f", "x_d"),
    Column("3sig_Xd", 8, ".2f", lambda r: 3 * r["sigma_x_d"]),
    Column("mu_Rd", 7, ".2f", "r_d"),
    Column("3sig_Rd", 8, ".2f", lambda r: 3 * r["sigma_r_d"]),
]


def format_history(history: list, title: str = "Feasible results (Tab. 3)") -> str:
    """The Tab. 3 layout of a ``search.run`` history (Y_d, X_d, Z_h [mm], R_d [deg]);
    event rows (no outputs) show their event."""
    return format_table(title, HISTORY_COLUMNS, history, empty="(no feasible design found)")


def format_design(design, title: str) -> str:
    """A (4, 5) design [deg] in the Tab. 4 layout."""
    d = np.asarray(design)
    cols = [Column("Function", 8, "s", "name", align="<")] + [
        Column(c + "_i", 7, ".1f", i) for i, c in enumerate("abcde")
    ]
    rows = [{"name": f"GF_{i + 1}", **dict(enumerate(d[i].tolist()))} for i in range(4)]
    return format_table(title, cols, rows)
