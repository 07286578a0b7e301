r"""Phase diagrams of a scan: b, mu_0 and the large-event fraction over two scanned parameters,
with the regimes of paper Sec. IV C marked (the small-event part vanishes; instability is lost).

Works on the dataset `jaxslip.scan` returns or on its netCDF file opened with xarray; matplotlib is
imported only when a figure is drawn.
"""

from __future__ import annotations

import numpy as np

from .._plotting import _pyplot

_PANELS = {
    "b": ("b_{estimator}", r"$b$ (natural-log $\mu$)", "viridis"),
    "mu_0": ("mu_0", r"crossover $\mu_0$", "cividis"),
    "large": ("fraction_positive", r"fraction of events with $\mu > 0$", "magma"),
}
_ESTIMATORS = ("maximum_likelihood", "least_squares")
_MISSING = "0.82"
_OUTLINE = None  # a dark outline, so white marks show on light cells and in the legend


def _select(ds, x: str, y: str, at: dict | None):
    """The dataset reduced to the plane (x, y): other dimensions fixed by `at` or of length 1."""
    at = dict(at or {})
    for name in (x, y):
        if name not in ds.variables:
            scanned = [d for d in ds.n_events.dims]
            raise ValueError(
                f"{name!r} is not a parameter of this scan; it scans {', '.join(scanned)}"
            )
    if x == y:
        raise ValueError(f"--x and --y are both {x!r}; choose two different parameters")
    grid = "point" not in ds.n_events.dims
    if grid:
        for name in (x, y):
            if name not in ds.n_events.dims:
                raise ValueError(
                    f"{name!r} is not a scanned dimension; the scan's dimensions "
                    f"are {', '.join(ds.n_events.dims)}"
                )
        others = [d for d in ds.n_events.dims if d not in (x, y)]
        for name in others:
            if name in at:
                try:
                    ds = ds.sel({name: at.pop(name)})
                except KeyError:
                    raise ValueError(
                        f"{name}={at.get(name)} is not a value of the scan; it has "
                        f"{name} = {ds[name].values.tolist()}"
                    ) from None
            elif ds.sizes[name] == 1:
                ds = ds.isel({name: 0})
            else:
                raise ValueError(
                    f"the scan also varies {name} ({ds[name].values.tolist()}); "
                    f"choose one value, e.g. at={{'{name}': {ds[name].values[0]}}}"
                )
    if at:
        raise ValueError(f"cannot fix {', '.join(at)}: not another dimension of this scan")
    return ds, grid


def _draw(ax, ds, x, y, variable, label, cmap, grid, figure):
    values = ds[variable]
    if grid:
        values = values.transpose(y, x)
        xs, ys = ds[x].values, ds[y].values
        image = ax.pcolormesh(
            np.arange(xs.size), np.arange(ys.size), values.values, cmap=cmap, shading="nearest"
        )
        ax.set_xticks(np.arange(xs.size), [f"{v:g}" for v in xs])
        ax.set_yticks(np.arange(ys.size), [f"{v:g}" for v in ys])
        vanish = ds.small_events_vanish.transpose(y, x).values
        lost = ds.instability_lost.transpose(y, x).values
        failed = (ds.status != "ok").transpose(y, x).values
        gy, gx = np.meshgrid(np.arange(ys.size), np.arange(xs.size), indexing="ij")
    else:
        image = ax.scatter(
            ds[x].values, ds[y].values, c=values.values, cmap=cmap, s=160, marker="s"
        )
        vanish, lost = ds.small_events_vanish.values, ds.instability_lost.values
        failed = (ds.status != "ok").values
        gx, gy = ds[x].values, ds[y].values
    figure.colorbar(image, ax=ax, label=label)
    ax.set_facecolor(_MISSING)  # nan: not measurable at this point
    marks = []
    for mask, marker, colour, name in (
        (vanish, "x", "white", "small-event part vanishes"),
        (lost, "o", "red", "instability lost (no events with $\\mu > 0$)"),
        (failed, "s", "black", "run failed"),
    ):
        mask = np.asarray(mask, bool)
        if mask.any():
            style = {"c": colour} if marker == "x" else {"facecolors": "none", "edgecolors": colour}
            marks.append(
                ax.scatter(
                    np.asarray(gx)[mask],
                    np.asarray(gy)[mask],
                    marker=marker,
                    s=80,
                    linewidths=1.8,
                    label=name,
                    path_effects=_OUTLINE,
                    **style,
                )
            )
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    return marks


def plot_scan(
    ds,
    x: str,
    y: str,
    *,
    at: dict | None = None,
    estimator: str = "maximum_likelihood",
    title: str | None = None,
):
    """Three panels over the plane (x, y): b, mu_0 and the fraction of events with mu > 0.

    Points where the small-event part vanishes are crossed (white x), points where instability is
    lost are ringed (red o), failed runs are boxed (black square): the criteria are the dataset's
    `small_events_vanish` / `instability_lost` attributes (`jaxslip.ScanRegimes`).

    **Arguments:**

    - `ds`: a scan dataset (`jaxslip.scan`, or `xarray.open_dataset("scan.nc")`).
    - `x`, `y`: two scanned parameters (dimensions of a grid, coordinates of a list).
    - `at`: values for the grid's other dimensions, e.g. `{"s1": 60}` (dimensions of length 1
      need none).
    - `estimator`: `"maximum_likelihood"` (default) or `"least_squares"` for the b panel.
    - `title`: figure title (default: the scan's size and realizations).

    **Returns:** the matplotlib `Figure`.

    **Example:**

    ```python
    import jaxslip
    ds = jaxslip.scan({"k": [250, 400], "gamma": [3, 6]}, chain=jaxslip.Chain(n_blocks=16),
                      cycles=10, burn_cycles=2)
    jaxslip.plot_scan(ds, "k", "gamma").savefig("phase.png", dpi=120)
    ```
    """
    if estimator not in _ESTIMATORS:
        raise ValueError(f"estimator={estimator!r}; choose {' or '.join(_ESTIMATORS)}")
    plane, grid = _select(ds, x, y, at)
    plt = _pyplot()
    global _OUTLINE
    if _OUTLINE is None:
        from matplotlib import patheffects

        _OUTLINE = [patheffects.withStroke(linewidth=3.2, foreground="black")]
    figure, axes = plt.subplots(1, 3, figsize=(15.5, 4.4), layout="constrained")
    marks = []
    for ax, (variable, label, cmap) in zip(axes, _PANELS.values()):
        variable = variable.format(estimator=estimator)
        marks = _draw(ax, plane, x, y, variable, label, cmap, grid, figure) or marks
        ax.set_title(
            label + (f" ({estimator.replace('_', ' ')})" if variable.startswith("b_") else ""),
            fontsize="medium",
        )
    from matplotlib.patches import Patch

    handles = [*marks, Patch(facecolor=_MISSING, label="grey: not measurable (nan)")]
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize="small")
    realizations = ds.attrs.get("realizations", "?")
    figure.suptitle(
        title
        or f"{int(np.prod([ds.sizes[d] for d in ds.n_events.dims]))} points, "
        f"{realizations} realization(s) each",
        fontsize="medium",
    )
    return figure
