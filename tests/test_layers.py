"""The package's layers: every import, at module level or inside a function, runs down the stack
``mining_env`` < ``moiim`` < ``baselines`` < ``leaderboard``, and no module imports itself through others."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("mining_env", "moiim", "baselines", "leaderboard")
"""From the bottom up: the environment, the learners' shared pieces (the run layer among them) and MOI-IM, the
baselines and the learner registry, the harness that reads what runs wrote."""


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``'s)."""
    found = {}
    for layer in LAYERS:
        for path in sorted((ROOT / layer).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(path: Path, known: dict[str, Path]) -> set[str]:
    """The package's modules that ``path`` imports anywhere in it."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # ``from a.b import c``: the module a.b.c where c is one, else a.b
            names.update(f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in known else node.module
                         for alias in node.names)
    return {name for name in names if name in known}


def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports(path, known) - {name} for name, path in known.items()}


def layer(module: str) -> int:
    return LAYERS.index(module.split(".")[0])


def test_no_import_runs_up_the_layers():
    upward = sorted(f"{source} imports {target}" for source, targets in graph().items() for target in targets
                    if layer(target) > layer(source))
    assert not upward, "imports from a lower layer into a higher one:\n" + "\n".join(upward)


def test_no_module_imports_itself_through_others():
    edges, cycles = graph(), []
    state: dict[str, str] = {}  # "open" while on the walk's path, "done" once every module below it is

    def walk(module: str, path: list[str]) -> None:
        state[module] = "open"
        for target in sorted(edges[module]):
            if state.get(target) == "open":
                cycles.append(" -> ".join(path[path.index(target):] + [target]))
            elif target not in state:
                walk(target, path + [target])
        state[module] = "done"

    for module in sorted(edges):
        if module not in state:
            walk(module, [module])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_walk_sees_the_imports_it_checks():
    edges = graph()
    assert "moiim.run.loop" in edges["moiim.run.cli"] or "moiim.run.directory" in edges["moiim.run.cli"]
    assert "moiim.train" in edges["baselines.learners"] and "baselines.learners" in edges["leaderboard.sweep"]
    assert "moiim.run.plot" in edges["moiim.run.loop"]  # imported inside train(): function-level imports count
