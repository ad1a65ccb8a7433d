"""The kit's shape, checked (``shared/DESIGN.md``): one-way imports and ground truth only in sim, eval and experiments.

Every module's imports are read with ``ast`` (top-level and inside functions alike) and checked
against the dependency order of paper Fig. 1::

    errors/geometry/scan/timing/paths/sensors/stages/console -> floorplan -> perception
        -> localization -> graph -> navigation -> sim -> eval (the evaluator) -> experiments
        -> harness (commands: the command line and its benchmarks; __main__, reproduce, pipeline, architecture)

A module may import only modules of its own rank or lower, and the import graph has no cycle, so
the robot-side stages can never import ``fprepro.sim``, ``fprepro.eval`` or ``fprepro.experiments``, the only places that
hold the true pose and the true scale; robot-side code must not even name them
(:func:`ground_truth_violations`).  The rule has no exemption: every module of a robot-side package
has its stage's rank, and the commands that drive a stage in the simulator live in
:mod:`fprepro.commands`, at the harness rank.  Each check is a function of a source tree, so a test can show
that it fails on a copy of the package with an offending import.  Notebook 00 draws the graph.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import networkx as nx

PACKAGE = Path(__file__).resolve().parent

RANKS = {"floorplan": 1, "perception": 2, "localization": 3, "graph": 4, "navigation": 5, "sim": 6, "eval": 7, "experiments": 8}
HARNESS_RANK = 9
HARNESS_TOP = {"commands", "__main__", "reproduce", "pipeline", "architecture"}     # fprepro.X at the harness rank
ROBOT_SIDE = ("floorplan", "perception", "localization", "graph", "navigation")
# names that only the simulator and the evaluator may use
GROUND_TRUTH = re.compile(r"\b(true_meters_per_pixel|meters_per_pixel|GroundTruth|ground_truth|true_xy|true_pose"
                          r"|true_poses|true_scale|scale_true)\b")


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def rank(module: str) -> int:
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in HARNESS_TOP:
        return HARNESS_RANK
    return RANKS.get(parts[1], 0) if len(parts) >= 2 else 0


def modules(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def imports(path: Path, name: str, known: set[str]) -> list[tuple[str, int, bool]]:
    """``(imported fprepro module, line, nested in a function)`` for every import in a file."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nested = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
              for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            if t == "fprepro" or t.startswith("fprepro."):
                while t not in known and "." in t:
                    t = t.rpartition(".")[0]
                out.append((t, node.lineno, id(node) in nested))
    return out


def import_violations(root: Path) -> list[str]:
    """Imports against the dependency order, and import cycles, in the package at ``root``."""
    mods = modules(root)
    known = set(mods)
    graph = nx.DiGraph()
    bad = []
    for name, path in mods.items():
        graph.add_node(name)
        for target, line, _ in imports(path, name, known):
            if target == name:
                continue
            if target != "fprepro" and not name.startswith(target + "."):   # a package's __init__ is not a dependency
                graph.add_edge(name, target)
            if rank(target) > rank(name):
                bad.append(f"{path.relative_to(root.parent)}:{line}: {name} (rank {rank(name)}) imports "
                           f"{target} (rank {rank(target)}), against the one-way order")
    for cycle in nx.simple_cycles(graph):
        bad.append("import cycle: " + " -> ".join(cycle + cycle[:1]))
    return bad


def ground_truth_violations(root: Path) -> list[str]:
    """Robot-side code (every module of a robot-side package) that names the true pose or the true scale."""
    bad = []
    for name, path in modules(root).items():
        parts = name.split(".")
        if len(parts) < 2 or parts[1] not in ROBOT_SIDE:
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            m = GROUND_TRUTH.search(line)
            if m:
                bad.append(f"{path.relative_to(root.parent)}:{i}: robot-side code names ground truth ({m.group(1)})")
    return bad


def _explained(lines: list[str], i: int) -> bool:
    """A comment on the import's line or anywhere in the block of imports and comments just above it."""
    while i >= 0:
        text = lines[i].strip()
        if "#" in text:
            return True
        if not (text.startswith(("import ", "from ")) or text == "" or text.endswith((",", "(")) or
                text.endswith(")") and not text.startswith(("def ", "return"))):
            return False
        i -= 1
    return False


def unexplained_nested_imports(root: Path) -> list[str]:
    """Imports inside functions without a comment (on the line or the line above) saying why."""
    bad = []
    mods = modules(root)
    for name, path in mods.items():
        lines = path.read_text().splitlines()
        for target, line, nested in imports(path, name, set(mods)):
            if nested and not _explained(lines, line - 1):
                bad.append(f"{path.relative_to(root.parent)}:{line}: import of {target} inside a function, no reason given")
    return bad


def import_graph(root: Path = PACKAGE) -> nx.DiGraph:
    """Top-level dependency graph (``floorplan -> geometry`` ...); each node has the ``rank`` of its
    lowest module, harness modules (commands, reproduce, ...) left out so the stages' own flow shows."""
    mods = modules(root)
    top = lambda m: m.split(".")[1] if "." in m else "fprepro"
    g = nx.DiGraph()
    for name in mods:
        if rank(name) < HARNESS_RANK:
            g.add_node(top(name), rank=min(g.nodes[top(name)].get("rank", 99), rank(name)) if top(name) in g
                       else rank(name))
    for name, path in mods.items():
        if rank(name) == HARNESS_RANK:
            continue
        for target, _, _ in imports(path, name, set(mods)):
            a, b = top(name), top(target)
            if a != b and b != "fprepro" and b in g:
                g.add_edge(a, b)
    return g


def draw_import_graph(ax, root: Path = PACKAGE) -> None:
    """The dependency graph drawn by rank (data flows upward into the harness); shared modules at the bottom."""
    g = import_graph(root)
    by_rank: dict[int, list[str]] = {}
    for n, r in sorted(g.nodes(data="rank")):
        by_rank.setdefault(r, []).append(n)
    pos = {}
    for r, names in by_rank.items():
        for i, n in enumerate(names):
            pos[n] = ((i + 1) / (len(names) + 1), r)
    for a, b in g.edges:
        (x0, y0), (x1, y1) = pos[a], pos[b]
        ax.annotate("", (x1, y1), (x0, y0), arrowprops=dict(arrowstyle="->", color="#8899aa", lw=0.6,
                                                            shrinkA=12, shrinkB=12))
    for n, (x, y) in pos.items():
        robot = n in ROBOT_SIDE
        ax.text(x, y, n, ha="center", va="center", fontsize=8,
                bbox=dict(boxstyle="round", fc="#e8f0fb" if robot else "#fdf0e0" if n in ("sim", "eval", "experiments") else "#eeeeee",
                          ec="#30507a"))
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.7, max(by_rank) + 0.7)
    ax.set_yticks(sorted(by_rank))
    ax.set_ylabel("rank (imports only point down)")
    ax.set_xticks([])
