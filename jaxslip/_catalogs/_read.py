"""Reading a measured event catalog: a CSV or whitespace-separated file, one column of sizes,
optional filters on other columns, missing values counted.

The file may have a header row (names) or none (columns are then named 1, 2, ...); lines
starting with `#` are comments. The delimiter is a comma, a semicolon or a tab if the first row
holds one, else runs of whitespace. A cell that is empty, `nan`, `NA`, `NaN` or `null` is missing
(and, with `missing=(0.0,)`, a value the catalog uses to mean missing, such as the 0.0 of some
magnitude lists). Rows that a filter drops and rows whose value is missing are counted, never
silently lost.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from ._kinds import AbstractCatalogKind, Magnitudes

MISSING_TEXT = frozenset({"", "nan", "na", "n/a", "null", "none", "-"})
# Header names taken as the size column when none is named, per kind (lower case).
DEFAULT_COLUMNS = {
    "magnitude": ("magnitude", "mag", "mw", "ml", "m"),
    "log-moment": ("log_moment", "logm0", "log10_moment", "log_m0"),
    "moment": ("moment", "m0", "seismic_moment", "amplitude"),
}


@dataclasses.dataclass(frozen=True)
class Catalog:
    """An event catalog read from a file: the sizes of its events on the column's axis.

    **Fields:**

    - `x`: the events' sizes on the axis of `kind` (magnitudes; log10 M; ln M), missing values and
      filtered rows removed; `mu` (property): the same as mu = ln M.
    - `kind`: `jaxslip.Magnitudes(...)`, `jaxslip.LogMoments(...)` or `jaxslip.Moments(...)`.
    - `column`: the column read; `source`: the file (or "" for arrays).
    - `n_rows`: data rows in the file; `n_filtered`: rows the filters dropped; `n_missing`: rows
      kept by the filters whose value was missing.
    - `filters`: the filters applied, as `(column, operator, value)`.
    """

    x: np.ndarray
    kind: AbstractCatalogKind
    column: str = ""
    source: str = ""
    n_rows: int = 0
    n_filtered: int = 0
    n_missing: int = 0
    filters: tuple = ()

    @property
    def mu(self) -> np.ndarray:
        return self.kind.mu(self.x)

    @property
    def n_events(self) -> int:
        return int(self.x.size)

    @classmethod
    def from_values(cls, values, kind: AbstractCatalogKind | None = None) -> Catalog:
        """A catalog from an array of values of `kind` (default magnitudes, c = 1.5); NaNs count
        as missing."""
        kind = Magnitudes() if kind is None else kind
        values = np.asarray(values, float).ravel()
        finite = np.isfinite(values)
        if not finite.any():
            raise ValueError("every value is missing (nan): there is no event to read")
        return cls(
            x=kind.axis(values[finite]),
            kind=kind,
            n_rows=values.size,
            n_missing=int((~finite).sum()),
        )

    def describe(self) -> str:
        """One line: what was read, kept and dropped."""
        where = ", ".join(f"{c}{o}{v}" for c, o, v in self.filters)
        return (
            f"{self.source or 'values'}: column {self.column or '-'} ({self.kind.name}): "
            f"{self.n_rows} rows, {self.n_filtered} dropped by the filters"
            f"{f' ({where})' if where else ''}, {self.n_missing} missing, "
            f"{self.n_events} events"
        )


def _parse_filter(text: str) -> tuple[str, str, str]:
    for operator in ("!=", "="):
        if operator in text:
            column, value = text.split(operator, 1)
            if column.strip():
                return column.strip(), operator, value.strip()
    raise ValueError(
        f"filter {text!r} is not COLUMN=VALUE or COLUMN!=VALUE (e.g. event_type=earthquake)"
    )


def _rows(path: Path) -> tuple[list[str], list[list[str]], bool]:
    with path.open(newline="", encoding="utf-8-sig") as handle:
        lines = [ln for ln in handle if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"catalog {path} holds no data rows")
    first = lines[0]
    delimiter = next((d for d in (",", ";", "\t") if d in first), None)
    if delimiter is None:
        rows = [ln.split() for ln in lines]
    else:
        rows = [[c.strip() for c in row] for row in csv.reader(lines, delimiter=delimiter)]
    header = not all(_is_number(c) or c.lower() in MISSING_TEXT for c in rows[0])
    if header:
        return rows[0], rows[1:], True
    return [str(i + 1) for i in range(max(len(r) for r in rows))], rows, False


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _value(text: str, missing: tuple[float, ...]) -> float:
    if text.strip().lower() in MISSING_TEXT:
        return math.nan
    value = float(text)  # a non-number raises; the caller names the row
    return math.nan if value in missing else value


def read_catalog(
    path: str | os.PathLike,
    *,
    column: str | None = None,
    kind: AbstractCatalogKind | None = None,
    where: tuple[str, ...] | list[str] = (),
    missing: tuple[float, ...] = (),
) -> Catalog:
    r"""Read the sizes of a catalog's events from a CSV or whitespace-separated file.

    $$\mu = \ln M$$ of every kept event follows from the column's kind (`jaxslip.Magnitudes`:
    $\mu = \ln 10\,(c\,m + 9.1)$; `jaxslip.LogMoments`; `jaxslip.Moments`).

    **Arguments:**

    - `path`: the file (a header row of names, or none: columns 1, 2, ...; `#` comments).
    - `column`: the column of sizes, by name or 1-based number (default: the only column, or a
      column named like the kind: magnitude, mag, mw, ml; moment, m0; log_moment).
    - `kind`: what the column holds (default `jaxslip.Magnitudes(scale=1.5)`).
    - `where`: filters `"COLUMN=VALUE"` or `"COLUMN!=VALUE"` (all must hold), e.g.
      `("event_type=earthquake",)`.
    - `missing`: values that mean "missing" in this catalog (e.g. `(0.0,)`), besides empty cells
      and nan/NA/null.

    **Returns:** a `jaxslip.Catalog` (the kept values and the counts of what was dropped).

    **Example:**

    ```python
    import jaxslip
    catalog = jaxslip.read_catalog("catalog_sed.csv", where=("event_type=earthquake",))
    print(catalog.describe())
    ```
    """
    kind = Magnitudes() if kind is None else kind
    if not isinstance(kind, AbstractCatalogKind):
        raise TypeError(f"kind must be jaxslip.Magnitudes, LogMoments or Moments, got {kind!r}")
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"catalog {path}: no such file")
    names, rows, _ = _rows(path)
    index = {n: i for i, n in enumerate(names)}
    lowered = {n.lower(): i for i, n in enumerate(names)}
    filters = tuple(_parse_filter(f) for f in where)
    for name, _, _ in filters:
        if name not in index:
            raise ValueError(
                f"filter on {name!r}: {path} has no such column; its columns are {', '.join(names)}"
            )
    if column is None:
        numeric = [
            i for i in range(len(names)) if any(i < len(r) and _is_number(r[i]) for r in rows[:50])
        ]
        guess = [lowered[n] for n in DEFAULT_COLUMNS[kind.name] if n in lowered]
        if len(names) == 1:
            col = 0
        elif guess:
            col = guess[0]
        else:
            raise ValueError(
                f"{path} has {len(names)} columns ({', '.join(names)}); name the one with the "
                f"event sizes (--column NAME); the numeric ones are "
                f"{', '.join(names[i] for i in numeric) or 'none'}"
            )
    elif column in index:
        col = index[column]
    elif column.isdigit() and 1 <= int(column) <= len(names):
        col = int(column) - 1
    else:
        raise ValueError(f"column {column!r} is not in {path}; its columns are {', '.join(names)}")
    values, n_filtered, n_text = [], 0, 0
    missing = tuple(float(m) for m in missing)
    for number, row in enumerate(rows, start=1):
        cells = row + [""] * (len(names) - len(row))
        if not all((cells[index[c]] == v) == (op == "=") for c, op, v in filters):
            n_filtered += 1
            continue
        try:
            values.append(_value(cells[col], missing))
        except ValueError:
            n_text += 1
            values.append(math.nan)
    values = np.asarray(values, float)
    kept = len(rows) - n_filtered
    if kept == 0:
        seen = {
            c: sorted({(r + [""] * len(names))[index[c]] for r in rows})[:8] for c, _, _ in filters
        }
        raise ValueError(
            f"the filters {', '.join(''.join(f) for f in filters)} drop every one of the "
            f"{len(rows)} rows of {path}; the values there are "
            + "; ".join(f"{c}: {', '.join(v)}" for c, v in seen.items())
        )
    if n_text == kept:
        raise ValueError(
            f"column {names[col]!r} of {path} holds no numbers; choose a numeric column "
            "with --column"
        )
    if n_text > 0.01 * kept:
        raise ValueError(
            f"column {names[col]!r} of {path}: {n_text} of {kept} cells are not numbers; "
            "is it the column of sizes?"
        )
    finite = np.isfinite(values)
    if not finite.any():
        raise ValueError(
            f"every value of column {names[col]!r} in {path} is missing ({kept} rows); "
            "there is no event to fit"
        )
    return Catalog(
        x=kind.axis(values[finite]),
        kind=kind,
        column=names[col],
        source=str(path),
        n_rows=len(rows),
        n_filtered=n_filtered,
        n_missing=int((~finite).sum()),
        filters=filters,
    )
