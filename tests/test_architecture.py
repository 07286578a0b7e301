"""The package's shape: its public API, and an architecture that holds (docs/architecture.md).

- The public API is a literal list, taken from the tree before the restructuring into
  subpackages: every name stays importable from `jaxslip`, and no name appears by accident.
- The import graph of the package, read from the source (every `import` statement, those inside
  functions included, relative ones resolved), has no cycle, and every edge between two
  subpackages points down `LAYERS`.
- No module is over `MAX_LINES` lines and no folder holds more than `MAX_MODULES` modules.
"""

import ast
import importlib
import pathlib
import subprocess
import sys
import types

import pytest

import jaxslip

# `sorted(n for n in dir(jaxslip) if not n.startswith("_"))` before the restructuring (no
# submodule among them). `PackageNotFoundError` came in with `__version__`'s import and stays;
# `FreeLiteral` (the literal reading of the free ends) was added since. Issue 14 (fits to lab
# curves) added AbstractNormalization, AllEvents, FitProfile, FreeOffset, ObservedEvents,
# TargetFit, lab_curve, plot_fit_profile, prepare_ensembles and profile_fit. The Carlson-Langer
# chain (issue 17) added AbstractFrictionLaw, CarlsonLangerParams, CarlsonLangerPlan, Law1989,
# Law1991 and compare_models. Measured catalogs (issue 28) added AbstractCatalogKind,
# AbstractCompleteness, Catalog, CatalogStatistics, GoodnessOfFit, LogMoments, Magnitudes,
# MaximumCurvature, ModelReach, Moments, ReachRange, catalog_curve, catalog_statistics,
# describe_fit, fit_carlson_langer and read_catalog. Issue 30 added CentralDifferences (the fit's
# default estimator).
PUBLIC_API = [
    "AbstractBoundary",
    "AbstractCatalogKind",
    "AbstractCompleteness",
    "AbstractFrictionLaw",
    "AbstractGradientEstimator",
    "AbstractInitialCondition",
    "AbstractNormalization",
    "AbstractStatistic",
    "AbstractTarget",
    "AllEvents",
    "BFit",
    "BTarget",
    "CarlsonLangerParams",
    "CarlsonLangerPlan",
    "Catalog",
    "CatalogStatistics",
    "CentralDifferences",
    "Chain",
    "CheckpointError",
    "CpuWorkers",
    "CrossoverFit",
    "CurveTarget",
    "Ensemble",
    "EnsembleEventDetector",
    "EnsembleRun",
    "EventDetector",
    "EventOptions",
    "EventRate",
    "EventSummary",
    "Events",
    "FiniteDifferences",
    "FitProfile",
    "FitResult",
    "Free",
    "FreeLiteral",
    "FreeOffset",
    "GaussNewton",
    "Given",
    "GoodnessOfFit",
    "GradientCheck",
    "GradientEstimate",
    "Integrator",
    "Job",
    "Law1989",
    "Law1991",
    "LeastSquaresB",
    "LogMoments",
    "LyapunovExponents",
    "MagnitudeDistribution",
    "Magnitudes",
    "MaximumCurvature",
    "MaximumLikelihoodB",
    "ModelReach",
    "Moments",
    "ObservedEvents",
    "OnUnstableDt",
    "PackageNotFoundError",
    "Params",
    "PathwiseForward",
    "PathwiseGrowth",
    "PathwiseReverse",
    "Periodic",
    "Plan",
    "Potential",
    "RK4",
    "RandomOffsets",
    "ReachRange",
    "Run",
    "SavedRun",
    "ScanBatching",
    "ScanConfigurationError",
    "ScanRegimes",
    "ScanStatistics",
    "SimulationError",
    "Smoothed",
    "SmoothedLogDensity",
    "Snapshot",
    "SymplecticEuler",
    "TargetFit",
    "Uniform",
    "UnstableStepWarning",
    "VelocityVerlet",
    "bootstrap_groups",
    "bootstrap_groups_from_time",
    "catalog_curve",
    "catalog_statistics",
    "compare_models",
    "compare_to_reference",
    "default_estimator",
    "describe_fit",
    "detect_events",
    "differentiable_statistic",
    "estimate_value",
    "fit",
    "fit_b_least_squares",
    "fit_b_maximum_likelihood",
    "fit_carlson_langer",
    "fit_crossover",
    "lab_curve",
    "label_points",
    "load_run",
    "load_target_curve",
    "lyapunov_exponents",
    "magnitude_distribution",
    "make_plan",
    "paper_jobs",
    "pathwise_growth",
    "plot_block_displacements",
    "plot_cumulative_displacement",
    "plot_distribution_comparison",
    "plot_event_times",
    "plot_fit",
    "plot_fit_profile",
    "plot_magnitude_distribution",
    "plot_magnitude_time",
    "plot_scan",
    "plot_velocity_map",
    "predict_stable_dt",
    "prepare_ensembles",
    "profile_fit",
    "read_catalog",
    "replay",
    "reproduce",
    "save_run",
    "scan",
    "simulate",
    "summarize",
    "tail_diagnostics",
    "truncation_bound",
    "wells_per_side",
    "write_target_curve",
]


def test_public_api_is_unchanged():
    public = sorted(
        name
        for name in dir(jaxslip)
        if not name.startswith("_") and not isinstance(getattr(jaxslip, name), types.ModuleType)
    )
    assert public == PUBLIC_API
    # The names are loaded on first use (`jaxslip/__init__.py`): `dir()` and `__all__` list them
    # all beforehand, so that completion and `from jaxslip import *` see the whole API.
    assert sorted(n for n in jaxslip.__all__ if not n.startswith("_")) == PUBLIC_API
    for name in PUBLIC_API:
        namespace = {}
        exec(f"from jaxslip import {name}", namespace)
        assert namespace[name] is getattr(importlib.import_module("jaxslip"), name)


# ---------------------------------------------------------------------------------------------
# The import graph

PACKAGE = pathlib.Path(jaxslip.__file__).parent
# Counted on ruff-formatted code: ruff puts one argument per line where a call does not fit in
# 100 columns, which made the modules 1.4x as long as the hand-wrapped code that the first limit,
# 400 lines, was set on (25.6k lines against 18.2k for the same package, 2026-12-25).
MAX_LINES = 600
MAX_MODULES = 15

# Bottom to top: a module may import from its own layer (its own subpackage) and from the layers
# below, never from those above. `jaxslip` itself (the public API of `__init__.py`) sits just
# below the command line, which is a thin shell over it.
LAYERS = [
    ("_jax_configuration", "_custom_types", "_atomic"),
    ("_model",),
    ("_integration",),
    ("_events",),
    ("_statistics",),
    ("_simulation",),
    ("_io",),
    ("_plotting",),
    ("_gradients",),
    ("_fit",),
    ("_catalogs",),  # measured catalogs: curves for the fits, and what the model reaches
    ("_scans",),
    ("_paper",),
    ("",),  # jaxslip/__init__.py
    ("_cli", "__main__"),  # `python -m jaxslip` is the command line
]


def _modules(root: pathlib.Path) -> dict[str, tuple[pathlib.Path, bool]]:
    """Dotted name -> (file, is a package) of every module under `root`."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if package else parts)] = (path, package)
    return out


def import_graph(root: pathlib.Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, from every import statement in its source
    (module level or inside a function; absolute or relative). `from .x import y` counts as an
    import of `x.y` when that is a module, else of `x`."""
    modules = _modules(root)
    name = root.name
    graph = {}
    for module, (path, package) in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".") if package else module.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    base = ".".join(base + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                found = [
                    f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                    for alias in node.names
                ]
            else:
                continue
            for target in found:
                if target.split(".")[0] != name:
                    continue
                assert target in modules, f"{module} imports {target}, which does not exist"
                if target != module:
                    targets.add(target)
        graph[module] = targets
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a list of modules (first == last), or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == "open":
                return stack[stack.index(target) :] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def layer_of(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    for index, names in enumerate(LAYERS):
        if top in names:
            return index
    raise AssertionError(f"{module} belongs to no layer of LAYERS; add its folder there")


def upward_edges(graph: dict[str, set[str]]) -> list[str]:
    return sorted(
        f"{a} -> {b}" for a, targets in graph.items() for b in targets if layer_of(b) > layer_of(a)
    )


def test_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 50 and "jaxslip._cli._main" in graph["jaxslip._cli"]
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_point_down_the_layers():
    assert upward_edges(import_graph()) == []


def test_the_checks_see_a_cycle_and_an_upward_import():
    graph = {
        "jaxslip._model._a": {"jaxslip._model._b"},
        "jaxslip._model._b": {"jaxslip._cli"},
        "jaxslip._cli": {"jaxslip._model._a"},
    }
    assert find_cycle(graph) == [
        "jaxslip._cli",
        "jaxslip._model._a",
        "jaxslip._model._b",
        "jaxslip._cli",
    ]
    assert upward_edges(graph) == ["jaxslip._model._b -> jaxslip._cli"]


# ---------------------------------------------------------------------------------------------
# Sizes


def test_no_module_is_over_600_lines():
    long = {
        str(path.relative_to(PACKAGE)): n
        for path, _ in _modules(PACKAGE).values()
        if (n := len(path.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}


def test_no_folder_holds_more_than_15_modules():
    crowded = {
        str(folder.relative_to(PACKAGE.parent)): n
        for folder in [PACKAGE, *(p for p in PACKAGE.rglob("*") if p.is_dir())]
        if (n := len(list(folder.glob("*.py")))) > MAX_MODULES
    }
    assert crowded == {}


# ---------------------------------------------------------------------------------------------
# Import-time behaviour


def test_jax_is_configured_before_anything_else_is_imported():
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    first_import, first_call = tree.body[1], tree.body[2]  # after the docstring
    assert isinstance(first_import, ast.ImportFrom) and first_import.module == "_jax_configuration"
    assert ast.unparse(first_call) == "_configure()"


@pytest.mark.parametrize("heavy", ["matplotlib"])
def test_import_jaxslip_does_not_import_plotting(heavy):
    code = f"import sys, jaxslip; print({heavy!r} in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
