r"""What a fit to a catalog's curve says beyond its numbers: where the residuals lie, and a
parameter at a bound of its box.

**Residuals.** With $z_j = (\ln P_j^{\rm target} - \ln P_j^{\rm model}) / \sqrt{\sigma_j^2 +
s_j^2}$ at the fit ($s_j$ the model's sampling error):

- the largest $|z_j|$ and where they are (the curve's low end, middle, high end);
- the runs of one sign: far fewer runs than the $1 + 2 n_+ n_- / n$ expected of independent
  residuals (Wald and Wolfowitz), with a p-value below 0.01, means the shapes differ;
- a quadratic in mu fitted to $z$ (weighted): a significant curvature says which way the model
  bends against the target;
- the model's peak of system-spanning events (the most populated bin of its magnitudes above its
  crossover $\mu_0$), moved by the fitted offset: inside the target's window, it is where a
  power-law catalog and the model part.

**Bounds.** A fitted parameter within 2 % (in ln) of an end of its box is at the bound: the loss
falls beyond it, so the value is not a minimum and its error does not hold.
"""

from __future__ import annotations

import math

import numpy as np

AT_BOUND = 0.02  # in ln theta: within 2 % of an end of the box
RUNS_P = 0.01


def _runs_p(signs: np.ndarray) -> tuple[int, float, float]:
    """(runs, expected, one-sided p of so few) for a sequence of signs (normal approximation)."""
    from scipy.stats import norm

    n_plus, n_minus = int(np.sum(signs > 0)), int(np.sum(signs < 0))
    n = n_plus + n_minus
    runs = 1 + int(np.sum(signs[1:] != signs[:-1]))
    if n_plus == 0 or n_minus == 0:
        return runs, 1.0, 0.0 if n >= 6 else 1.0
    expected = 1 + 2 * n_plus * n_minus / n
    variance = (expected - 1) * (expected - 2) / (n - 1)
    p = float(norm.cdf((runs - expected + 0.5) / math.sqrt(variance))) if variance > 0 else 1.0
    return runs, expected, p


def describe_residuals(target_fit) -> list[str]:
    """Plain-word lines on where a curve's residuals lie at the fit (module docstring); empty
    for a b target.

    **Arguments:** `target_fit`: a `jaxslip.TargetFit` of a curve.

    **Returns:** a list of sentences.
    """
    target = target_fit.target
    if not hasattr(target, "log_density"):
        return []
    mu = np.asarray(target.mu, float)
    y = np.asarray(target.log_density, float)
    model = np.asarray(target_fit.fitted_value, float)
    sigma = np.asarray(target.sigmas, float) if target.sigma is not None else np.ones_like(mu)
    se = np.asarray(target_fit.fitted_value_stderr, float)
    total = np.sqrt(sigma**2 + np.where(np.isfinite(se), se, 0.0) ** 2)
    ok = np.isfinite(model) & np.isfinite(total) & (total > 0)
    if ok.sum() < 3:
        return ["too few points with a model value to describe the residuals"]
    mu, y, model, total = mu[ok], y[ok], model[ok], total[ok]
    z = (y - model) / total
    lines = []
    thirds = np.array_split(np.arange(mu.size), 3)
    part = ["low end", "middle", "high end"]
    worst = int(np.argmax(np.abs(z)))
    where = next(part[k] for k, idx in enumerate(thirds) if worst in idx)
    lines.append(
        f"largest residual z = {z[worst]:+.1f} at mu = {mu[worst]:.4g} (the curve's {where}; "
        f"z = (target - model) / error); rms z {math.sqrt(np.mean(z**2)):.2f} over {z.size} "
        "points (1 if the model and the errors are right); by third: "
        + ", ".join(
            f"{part[k]} {math.sqrt(np.mean(z[idx] ** 2)):.1f}" for k, idx in enumerate(thirds)
        )
    )
    runs, expected, p = _runs_p(np.sign(z[z != 0]))
    if p < RUNS_P:
        lines.append(
            f"the residuals change sign {runs - 1} times, against {expected - 1:.1f} expected of "
            f"independent ones (p = {p:.2g}): the model's curve has another shape than the "
            "target's, not just noise"
        )
    if mu.size >= 5:
        x = (mu - mu.mean()) / (mu.max() - mu.min())
        coefficients, cov = np.polyfit(x, z, 2, cov="unscaled")
        curvature, error = coefficients[0], math.sqrt(cov[0, 0])
        if abs(curvature) > 3 * error:
            bend = (
                "the model lies below the target at both ends of the window and above it in the "
                "middle (it bends down against the target's line)"
                if curvature > 0  # z = target - model is highest at the ends
                else "the model lies above the target at both ends and below it in the middle "
                "(it bends up against the target's line)"
            )
            lines.append(f"{bend}: curvature of z {curvature:+.1f} +/- {error:.1f}")
    peak = _large_event_peak(target_fit)
    if peak is not None:
        lo, hi = mu.min() - target.bin_width / 2, mu.max() + target.bin_width / 2
        inside = lo <= peak <= hi
        lines.append(
            f"the model's peak of system-spanning events lies at mu = {peak:.4g} in the target's "
            + (
                f"units, inside its window [{lo:.4g}, {hi:.4g}]: there the model's ln P rises "
                "while a power-law catalog keeps falling"
                if inside
                else f"units, outside its window [{lo:.4g}, {hi:.4g}]"
            )
        )
    return lines


def _large_event_peak(target_fit) -> float | None:
    """The model's peak of system-spanning events in the target's units, or None."""
    from ._reach import _branch

    events = np.asarray(target_fit.fitted_mu, float)
    if events.size < 50 or target_fit.offset is None:
        return None
    width = 0.05
    edges = np.arange(events.min(), events.max() + 2 * width, width)
    counts = np.histogram(events, bins=edges)[0]
    centres = 0.5 * (edges[1:] + edges[:-1])
    _, mu0 = _branch(counts, centres)
    above = centres > mu0
    if not above.any() or counts[above].sum() < 10 or mu0 >= centres[-1] - 0.5:
        return None
    k = max(1, round(0.25 / width))
    smooth = np.convolve(counts, np.ones(k) / k, mode="same")
    peak = centres[above][int(np.argmax(smooth[above]))]
    return float(peak + target_fit.offset)


def bound_warnings(params: dict, bounds: dict) -> list[str]:
    """A sentence for every fitted parameter at an end of its box (module docstring).

    **Arguments:** `params`, `bounds`: a `jaxslip.FitResult`'s (`{name: value}`,
    `{name: (lo, hi)}`).

    **Returns:** a list of sentences (empty when none is at a bound).
    """
    out = []
    for name, value in params.items():
        if name not in bounds or not (math.isfinite(value) and value > 0):
            continue
        lo, hi = bounds[name]
        if not (math.isfinite(lo) and math.isfinite(hi) and lo > 0):
            continue
        for end, word, reading in ((lo, "lower", "<="), (hi, "upper", ">=")):
            if abs(math.log(value / end)) < AT_BOUND:
                out.append(
                    f"{name} = {value:.4g} sits at the {word} bound of its box ({lo:g}, {hi:g}): "
                    f"the loss falls beyond it, so this is not a minimum and its error does not "
                    f"hold; read it as {name} {reading} {end:g}, or widen --bounds"
                )
    return out


def describe_fit(result) -> list[str]:
    """Plain-word lines on a fit to curves: where each curve's residuals lie and every fitted
    parameter at a bound of its box (module docstring).

    **Arguments:** `result`: a `jaxslip.FitResult` (of `jaxslip.fit` or
    `jaxslip.fit_carlson_langer`).

    **Returns:** a list of sentences.

    **Example:** `for line in jaxslip.describe_fit(result): print(line)`.
    """
    lines = []
    for target_fit in result.targets:
        name = getattr(target_fit.target, "name", "") or "the curve"
        lines += [f"{name}: {line}" for line in describe_residuals(target_fit)]
    box = {n: b for n, b in result.bounds.items() if n in result.params and n != "magnitude_offset"}
    return lines + bound_warnings({n: result.params[n] for n in box}, box)
