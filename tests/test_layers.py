"""The package's layers: every import, function-local ones included, goes to the same floor or
down, no module reaches itself through its imports, and no function is several (over 40
parameters or 100 lines).

Floors, lowest first: the ground's helpers (errors, files, colors, the bundled data), the
physics kernels, the controllers, the scene's configuration and build, the simulation loop, the
validation against experiments, the records of a run (run folder, rerun), the viewer and the
sweeps beside each other, the Python API, the CLI. A kernel knows nothing of a scene, a
scene nothing of a run, a run nothing of how it is recorded or shown.
"""

from __future__ import annotations

from pathlib import Path

from surfview.compile_cache import package_imports

PACKAGE = Path(__file__).resolve().parents[1] / "surfview"

FLOORS = [
    {"errors", "files", "colors", "data", "compile_cache", "interrupts"},
    {"physics"},
    {"control"},
    {"scene"},
    {"simulation"},
    {"validation"},
    {"record"},
    {"viewer", "sweeps"},
    {"api"},
    {"cli", "__main__", "__init__"},
]


def graph() -> dict[str, set[str]]:
    """Each module and the package's modules it imports, at any depth of its code (the graph
    the numba cache's invalidation reads too)."""
    return package_imports(PACKAGE)


def floor(module: str) -> int:
    room = module.split(".")[1] if "." in module else "__init__"
    for level, rooms in enumerate(FLOORS):
        if room in rooms:
            return level
    raise AssertionError(f"{module}: on no floor; add its package to FLOORS")


def test_every_module_is_on_a_floor_and_imports_only_its_own_or_lower():
    upward = sorted(f"{a} -> {b}" for a, targets in graph().items() for b in targets
                    if floor(b) > floor(a))
    assert not upward, "imports to a higher floor:\n" + "\n".join(upward)


def test_no_module_reaches_itself_through_its_imports():
    edges = graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done
    cycles = []

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(path[path.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_check_sees_function_local_imports_and_the_floors():
    """What the two tests rest on: a function-local import is found (the CLI imports the
    viewer inside a function), and an import from a higher floor would be reported."""
    cli = graph()["surfview.cli"]
    assert any(t.startswith("surfview.viewer") for t in cli)
    assert floor("surfview.physics.fluid") < floor("surfview.scene.build")
    assert floor("surfview.simulation.loop") < floor("surfview.record.outputs")
    assert floor("surfview.viewer.app") == floor("surfview.sweeps.sweep")


# a function larger than these is a sign that it holds several (its arguments, a record)
MOST_PARAMETERS = 40
MOST_LINES = 100


def oversized_functions(root: Path) -> list[str]:
    """Every function under ``root`` with more than MOST_PARAMETERS parameters or more than
    MOST_LINES lines (its decorators and docstring included), as 'path:name (params, lines)'."""
    import ast

    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                a = node.args
                params = (len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
                          + (a.vararg is not None) + (a.kwarg is not None))
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                lines = node.end_lineno - first + 1
                if params > MOST_PARAMETERS or lines > MOST_LINES:
                    found.append(f"{path.relative_to(root)}:{node.name} ({params}, {lines})")
    return found


def test_no_function_of_the_package_takes_over_40_parameters_or_runs_over_100_lines(tmp_path):
    """The step's arrays travel as named records (surfview.simulation.step.StepArrays and its
    members), not as argument runs; and the check sees a function that breaks either limit."""
    import surfview

    assert oversized_functions(Path(surfview.__file__).parent) == []
    many = ", ".join(f"a{i}" for i in range(41))
    (tmp_path / "wide.py").write_text(f"def wide({many}):\n    pass\n")
    (tmp_path / "long.py").write_text("@staticmethod\ndef long():\n" + "    x = 1\n" * 99)
    (tmp_path / "fits.py").write_text("def fits():\n" + "    x = 1\n" * 99)
    assert oversized_functions(tmp_path) == ["long.py:long (0, 101)", "wide.py:wide (41, 2)"]
