"""Reading the CSV tables a run folder holds: the rows after a checked header.

Shared by the single vehicle's and the fleet's readers (:mod:`dipolarnav._run_folder`,
:mod:`dipolarnav.fleet._run_folder`), so that both say the same one line for the same fault.
"""

from __future__ import annotations

import csv
from pathlib import Path

from ._errors import DipolarNavError

__all__ = ["read_csv_rows"]


def read_csv_rows(path: Path, columns: tuple[str, ...]) -> list[list[str]]:
    """The rows of ``path`` after its header, each with one field per column.

    Raises
    ------
    DipolarNavError
        One line naming the file: it does not exist or cannot be read, its header is not
        ``columns``, it has no rows after the header, or a row has the wrong number of fields.
    """
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise DipolarNavError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read ({err})") from None
    if not rows or tuple(rows[0]) != columns:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise DipolarNavError(f"{path}: header must be {','.join(columns)}, got {got}")
    body = rows[1:]
    if not body:
        raise DipolarNavError(f"{path}: no samples after the header")
    for r, row in enumerate(body):
        if len(row) != len(columns):
            raise DipolarNavError(f"{path}: line {r + 2}: {len(row)} fields, expected "
                                  f"{len(columns)}")
    return body
