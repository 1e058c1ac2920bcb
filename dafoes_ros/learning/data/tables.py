"""CSV/TXT tables with errors that name the file, row and column at fault.

A bad row (short, non-numeric, non-finite) is an error, or with ``counter.skip`` is dropped
and counted *without losing its place*: :class:`Table` keeps every good row's position among
the data rows, so a reader that pairs by position (row ``r`` with frame ``r``) or by stamp
never shifts the rows after a skipped one.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dafoes_ros.learning.data.clip import BadInputError, SkipCounter

#: ``Table.bad_stamps`` of a bad row whose stamp cannot be read either.
NO_STAMP = np.iinfo(np.int64).min


@dataclass(frozen=True)
class Table:
    """The rows of a numeric table, good ones kept, bad ones remembered by position.

    Attributes:
        values: (M, width) float64, the good rows in file order.
        lines: (M,) 1-based line number of each good row.
        rows: (M,) 0-based position of each good row among the data rows, bad ones counted.
        n_rows: Data rows, good and bad (trailing blank lines are not rows).
        bad_rows: Positions of the bad rows.
        stamps: (M,) int64 stamp column of the good rows, parsed exactly (``stamp`` given).
        bad_stamps: Stamp column of each bad row, :data:`NO_STAMP` where unreadable.
    """

    values: np.ndarray
    lines: np.ndarray
    rows: np.ndarray
    n_rows: int
    bad_rows: np.ndarray
    stamps: np.ndarray | None = None
    bad_stamps: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.values)

    def good_mask(self) -> np.ndarray:
        """(n_rows,) True at the positions of good rows."""
        mask = np.zeros(self.n_rows, dtype=bool)
        mask[self.rows] = True
        return mask


def read_header(path: Path) -> list[str]:
    """The first line of a CSV file, split into stripped names."""
    try:
        with path.open(newline='') as fh:
            first = next(csv.reader(fh), None)
    except OSError as exc:
        raise BadInputError(f'{path}: cannot read ({exc.strerror})') from None
    if not first:
        raise BadInputError(f'{path}: empty file')
    return [name.strip() for name in first]


def _int(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return int(value) if np.isfinite(value) else None


def read_table(path: Path, names: list[str], *, header: bool, counter: SkipCounter, finite: bool = True,
               positional: bool = False, stamp: int | None = None) -> Table:
    """Read a comma-separated numeric table with ``len(names)`` columns (extra columns ignored).

    Rows that are short, hold a non-number or (with ``finite``) a NaN/inf are an error naming
    ``path``, the 1-based line, the column and the reason, or are dropped and counted when
    ``counter.skip`` (the position of every other row is unchanged).

    Args:
        positional: Rows are paired by position: a blank line before the last row is a bad
            row (it holds a place) rather than ignored.
        stamp: Index in ``names`` of an integer stamp column, parsed exactly (int64, no float
            rounding of nanosecond stamps), also for bad rows where it can be read.
    """
    width = len(names)
    values: list[list[float]] = []
    lines: list[int] = []
    rows: list[int] = []
    stamps: list[int] = []
    bad_rows: list[int] = []
    bad_stamps: list[int] = []
    blanks: list[int] = []
    position = 0
    try:
        fh = path.open(newline='')
    except OSError as exc:
        raise BadInputError(f'{path}: cannot read ({exc.strerror})') from None
    with fh:
        reader = csv.reader(fh)
        if header:
            next(reader, None)
        for fields in reader:
            line = reader.line_num
            if not fields or (len(fields) == 1 and not fields[0].strip()):
                if positional:
                    blanks.append(line)
                continue
            for blank in blanks:  # a blank line inside the table held a row
                counter.fail('blank_rows', f'{path} line {blank}: blank line inside the table')
                bad_rows.append(position)
                bad_stamps.append(NO_STAMP)
                position += 1
            blanks.clear()
            parsed = _parse_row(path, line, fields, names, finite, counter)
            row_stamp = None
            if stamp is not None and len(fields) > stamp:
                row_stamp = _int(fields[stamp].strip())
            if parsed is None:
                bad_rows.append(position)
                bad_stamps.append(NO_STAMP if row_stamp is None else row_stamp)
            else:
                values.append(parsed)
                lines.append(line)
                rows.append(position)
                if stamp is not None:
                    if row_stamp is None:  # a finite float that int() rejects cannot happen; be safe
                        raise BadInputError(f'{path} line {line} column {names[stamp]}: not an integer stamp')
                    stamps.append(row_stamp)
            position += 1
    return Table(
        values=np.array(values, dtype=np.float64).reshape(-1, width),
        lines=np.array(lines, dtype=np.int64), rows=np.array(rows, dtype=np.int64), n_rows=position,
        bad_rows=np.array(bad_rows, dtype=np.int64),
        stamps=None if stamp is None else np.array(stamps, dtype=np.int64),
        bad_stamps=None if stamp is None else np.array(bad_stamps, dtype=np.int64),
    )


def _parse_row(path: Path, line: int, fields: list[str], names: list[str], finite: bool,
               counter: SkipCounter) -> list[float] | None:
    if len(fields) < len(names):
        counter.fail('short_rows', f'{path} line {line}: {len(fields)} values, expected {len(names)}')
        return None
    values: list[float] = []
    for name, text in zip(names, fields, strict=False):
        try:
            value = float(text)
        except ValueError:
            counter.fail('bad_values', f'{path} line {line} column {name}: not a number {text.strip()!r}')
            return None
        if finite and not np.isfinite(value):
            counter.fail('nan_rows', f'{path} line {line} column {name}: non-finite value {text.strip()}')
            return None
        values.append(value)
    return values
