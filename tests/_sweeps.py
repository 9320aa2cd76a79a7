"""What the sweep tests read back: the runs a sweep folder committed."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from dipolarnav._errors import DipolarNavError
from dipolarnav.experiments._sweep import _null_columns_typed, checked_design, read_committed


def read_results(directory: str | Path) -> pa.Table:
    """The runs of the parts ``directory`` committed, concatenated and sorted by run (an
    empty table if none).

    Raises
    ------
    DipolarNavError
        If committed parts are not as committed (all of them named).
    """
    directory = Path(directory)
    design = checked_design(directory)
    tables, problems, _ = read_committed(directory / "results", design)
    if problems:
        raise DipolarNavError("\n".join(problems))
    if not tables:
        return pa.table({})
    return pa.concat_tables(_null_columns_typed(tables),
                            promote_options="permissive").sort_by("run")
