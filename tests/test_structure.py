"""The shape of the package: imports (every one, lazy ones inside functions included) read from
the source with :mod:`ast`, as arrows between modules. The layers, top to bottom: the command
line (camcal.cli), the package's names (camcal/__init__), the calibration (camcal.calibration:
driver, stages, results; ``result.report()`` imports the report, a downward arrow), the report
(camcal.report, which reads results by their attributes), then detection and io."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "camcal"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


MODULES = _modules()


def _imports(name: str, path: Path) -> set[tuple[str, str]]:
    """``(module, name)`` of every import of camcal in the file (``name`` empty for
    ``import x``); relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {(a.name, "") for a in node.names if a.name.split(".")[0] == "camcal"}
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([mod] if mod else []))
            if mod.split(".")[0] == "camcal":
                out |= {(mod, a.name) for a in node.names}
    return out


def _arrows(name: str) -> set[str]:
    """The camcal modules ``name`` imports (``from pkg import mod`` is an arrow to the
    module)."""
    out = set()
    for mod, what in _imports(name, MODULES[name]):
        sub = f"{mod}.{what}"
        out.add(sub if sub in MODULES else mod)
    return out


def _under(mod: str, package: str) -> bool:
    return mod == package or mod.startswith(package + ".")


@pytest.mark.parametrize("name", [m for m in MODULES if _under(m, "camcal.report")])
def test_the_report_imports_neither_the_calibration_nor_the_command_line(name):
    bad = sorted(m for m in _arrows(name)
                 if _under(m, "camcal.calibration") or _under(m, "camcal.cli"))
    assert not bad, f"{name} imports {bad}: the report reads results, it sits below them"
    # the package's names (camcal/__init__) are above the report too: only its version
    root = {what for mod, what in _imports(name, MODULES[name]) if mod == "camcal"}
    assert root <= {"__version__"}, f"{name} imports {root} from camcal/__init__"


@pytest.mark.parametrize("name", [m for m in MODULES if _under(m, "camcal.calibration")])
def test_the_calibration_does_not_import_the_command_line(name):
    bad = sorted(m for m in _arrows(name) if _under(m, "camcal.cli"))
    assert not bad, f"{name} imports {bad}"


def test_no_cycle_between_the_command_line_modules():
    cli = [m for m in MODULES if _under(m, "camcal.cli")]
    graph = {m: sorted(a for a in _arrows(m) if a in cli and a != m) for m in cli}
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for n in graph[m]:
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path + [m, n]))
            if n not in state:
                visit(n, path + [m])
        state[m] = 2

    for m in cli:
        if m not in state:
            visit(m, [])
    # the two calibrate commands share camcal.cli._calibration, one direction only
    assert "camcal.cli.rig" in graph["camcal.cli.calibrate"]
    assert "camcal.cli.calibrate" not in graph["camcal.cli.rig"]


@pytest.mark.parametrize("name", [m for m in MODULES if not _under(m, "camcal.io")])
def test_only_io_imports_its_private_modules(name):
    bad = sorted(m for m in _arrows(name)
                 if _under(m, "camcal.io") and m.rpartition(".")[2].startswith("_"))
    assert not bad, f"{name} imports {bad}; use camcal.io.atomic / camcal.io.fields"


def test_the_structure_test_sees_the_imports():
    """It could fail: the lazy, function-level imports are arrows too."""
    arrows = _arrows("camcal.calibration.result")
    assert "camcal.report.html" in arrows  # result.report(): a lazy, downward arrow
    assert "camcal.calibration.files" in MODULES
    assert "camcal.report.data" in _arrows("camcal.calibration.files")


# --- the workflow and the batch ---------------------------------------------------------------
_ABOVE_THE_LIBRARY = ("camcal.cli", "camcal.fleet", "camcal.workflow")


@pytest.mark.parametrize("name", [m for m in MODULES if _under(m, "camcal.workflow")])
def test_the_workflow_imports_neither_the_command_line_nor_the_batch(name):
    bad = sorted(m for m in _arrows(name) if _under(m, "camcal.cli") or _under(m, "camcal.fleet"))
    assert not bad, f"{name} imports {bad}: the workflow sits below both"
    assert not {w for mod, w in _imports(name, MODULES[name]) if mod == "camcal"} - {
        "__version__", "io", "models"}, name


@pytest.mark.parametrize("name", [m for m in MODULES if _under(m, "camcal.fleet")])
def test_the_batch_does_not_import_the_command_line(name):
    bad = sorted(m for m in _arrows(name) if _under(m, "camcal.cli"))
    assert not bad, f"{name} imports {bad}"


@pytest.mark.parametrize("name", [m for m in MODULES if m != "camcal" and not any(
    _under(m, p) for p in _ABOVE_THE_LIBRARY)])
def test_the_library_imports_neither_the_workflow_nor_the_batch(name):
    bad = sorted(m for m in _arrows(name) if _under(m, "camcal.workflow")
                 or _under(m, "camcal.fleet"))
    assert not bad, f"{name} imports {bad}: the workflow and the batch sit above the library"


def test_the_batch_and_the_command_run_the_same_workflow():
    """One code path: ``camcal calibrate`` (one camera and a rig) and a batch's job call
    camcal.workflow.run; neither calibrates on its own."""
    for name in ("camcal.cli.calibrate", "camcal.cli.rig", "camcal.fleet.job"):
        imports = _imports(name, MODULES[name])
        assert {("camcal.workflow", "run"), ("camcal", "workflow")} & imports, name
        bad = sorted(m for m in _arrows(name) if _under(m, "camcal.calibration"))
        assert not bad, f"{name} imports {bad}: it calibrates through camcal.workflow"
    assert "camcal.cli.batch" in MODULES and "camcal.fleet.driver" in MODULES


# --- the whole table of layers -----------------------------------------------------------------
#: Each top-level module or package of camcal and its layer, top to bottom as in
#: docs/architecture.md. An arrow between two of them must point to a lower layer; within one
#: package anything goes. The private helpers (``camcal._*``) sit just above ``errors``.
LAYERS: dict[str, float] = {
    "cli": 100,
    "": 90,  # camcal/__init__: the public names
    "fleet": 80, "live": 80,
    "workflow": 70,
    "capture": 60,
    "calibration": 50,
    "report": 40,
    "detection": 32, "io": 30,
    "stereo": 27, "convert": 26,
    "undistort": 25, "comparison": 25, "validity": 25, "linear": 25, "optimize": 25,
    "synth": 25, "rig": 25,
    "camera": 20,
    "frames": 15,
    "geometry": 10,
    "models": 5, "targets": 5,
    "grid": 4,
    "errors": 0,
}


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _layer(module: str) -> float:
    top = _top(module)
    if top in LAYERS:
        return LAYERS[top]
    assert top.startswith("_"), (f"camcal.{top} is in no layer: add it to LAYERS and to "
                                 "docs/architecture.md")
    return 1


def _layer_faults() -> list[str]:
    faults = []
    for name in MODULES:
        for a in sorted(_arrows(name)):
            if a not in MODULES or _top(a) == _top(name):
                continue
            if a == "camcal" and {w for mod, w in _imports(name, MODULES[name])
                                  if mod == "camcal"} <= {"__version__"}:
                continue  # the version alone (camcal/_version.py through the package)
            if _layer(a) >= _layer(name):
                faults.append(f"{name} -> {a}")
    return faults


def test_every_arrow_points_down_the_table_of_layers():
    faults = _layer_faults()
    assert not faults, "arrows that run up or across the layers: " + ", ".join(faults)


def test_the_table_of_layers_could_fail(monkeypatch):
    """A planted upward arrow (the report importing the workflow) is found."""
    real = _arrows

    def planted(name):
        out = real(name)
        return out | {"camcal.workflow.run"} if name == "camcal.report.html" else out

    monkeypatch.setitem(globals(), "_arrows", planted)
    assert _layer_faults() == ["camcal.report.html -> camcal.workflow.run"]


# --- function size -----------------------------------------------------------------------------
def _functions():
    """``(module, qualified name, code lines without the docstring, parameters without self,
    public)`` of every function and method."""
    out = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))

        def visit(node, prefix, public_scope, name=name):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.ClassDef):
                    visit(child, f"{prefix}{child.name}.",
                          public_scope and not child.name.startswith("_"))
                elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    body = child.body
                    if (body and isinstance(body[0], ast.Expr)
                            and isinstance(body[0].value, ast.Constant)
                            and isinstance(body[0].value.value, str)):
                        body = body[1:]
                    lines = body[-1].end_lineno - body[0].lineno + 1 if body else 0
                    a = child.args
                    params = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
                    if params and params[0] in ("self", "cls"):
                        params = params[1:]
                    public = public_scope and (not child.name.startswith("_")
                                               or child.name == "__init__")
                    out.append((name, prefix + child.name, lines, len(params), public))
                    visit(child, f"{prefix}{child.name}.<locals>.", False)

        visit(tree, "", True)
    return out


FUNCTIONS = _functions()


def test_no_function_is_80_lines_long():
    long = sorted((n, f"{m}.{q}") for m, q, n, _, _ in FUNCTIONS if n >= 80)
    assert not long, f"functions of 80 lines or more (docstrings aside): {long}"


def test_only_public_keyword_conveniences_take_more_than_8_parameters():
    many = sorted((k, f"{m}.{q}") for m, q, _, k, public in FUNCTIONS if k > 8 and not public)
    assert not many, f"private functions of more than 8 parameters: {many}"
    assert any(k > 8 for *_, k, public in FUNCTIONS if public)  # the test sees them


def _cycle(graph: dict) -> list | None:
    """A cycle of ``graph`` (module -> modules it imports) as a path, or None."""
    state: dict[str, int] = {}
    for root in graph:
        if root in state:
            continue
        stack = [(root, iter(graph[root]))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(graph[nxt])))
                path.append(nxt)
    return None


def test_no_import_cycle_anywhere():
    """Between any two modules, a package's __init__ and its own modules aside (it lists
    them; they may take its names)."""
    graph = {}
    for m in MODULES:
        out = set()
        for a in _arrows(m):
            if a not in MODULES or a == m:
                continue
            if MODULES[a].name == "__init__.py" and _under(m, a):
                continue  # a module taking a name its own package lists
            if MODULES[m].name == "__init__.py" and _under(a, m):
                continue
            out.add(a)
        graph[m] = sorted(out)
    assert _cycle(graph) is None, "import cycle: " + " -> ".join(_cycle(graph))
    assert _cycle({"a": ["b"], "b": ["c"], "c": ["a"]}) == ["a", "b", "c", "a"]
