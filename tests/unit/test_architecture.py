"""Guards of the codebase: import direction, the wire wall, and docstrings (STYLE 1, 2, 11).

The imports of every module under planner/, mission/, link/, sim/ and scenes/ are read
with ``ast`` (imports inside functions included) and checked against the arrows:
planner -> mission <- link; sim and scenes import none of them; mission imports none of
them except ``mission/cli.py`` -> ``planner.verify`` (lazily, for ``--box``);
``planner/cli.py`` may also use ``scenes`` (to generate a demo scene on first use);
imaging/ (the photographs and the mosaic) may use ``mission`` and ``scenes`` only.
pymavlink lives in link/ (only ``link/wire.py``) and sim/.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("planner", "mission", "link", "sim", "scenes", "imaging")

# What each package may import from the others (its own package is always allowed).
ALLOWED: dict[str, set[str]] = {
    "planner": {"mission"},
    "mission": set(),
    "link": {"mission"},
    "sim": set(),
    "scenes": set(),
    "imaging": {"mission", "scenes"},
}
# Single modules allowed one more arrow: file -> the exact modules it may import.
EXCEPTIONS: dict[str, set[str]] = {
    "planner/cli.py": {"scenes"},
    "mission/cli.py": {"planner.verify"},
}
WIRE_PACKAGES = {"link", "sim"}
WIRE_MODULES_IN_LINK = {"link/wire.py"}


@dataclass(frozen=True)
class Import:
    """One imported module name, where it was imported."""

    file: str
    line: int
    module: str


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _package_of(rel: str) -> str:
    return rel.split("/", 1)[0]


def _imports(path: Path, root: Path = ROOT) -> list[Import]:
    """Every module ``path`` imports, absolute, with ``from a import b`` also as ``a.b``."""
    rel = path.relative_to(root).as_posix()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
    parts = rel[:-3].split("/")
    package = parts[:-1]
    found: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [Import(rel, node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append(Import(rel, node.lineno, module))
            found += [Import(rel, node.lineno, f"{module}.{alias.name}")
                      for alias in node.names if alias.name != "*"]
    return found


ALL_IMPORTS = [imp for path in _modules() for imp in _imports(path)]


def _is_under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _wrong_arrow(imp: Import) -> bool:
    source = _package_of(imp.file)
    target = imp.module.split(".", 1)[0]
    if target not in PACKAGES or target == source or target in ALLOWED[source]:
        return False
    allowed = EXCEPTIONS.get(imp.file, set())
    if any(_is_under(imp.module, ok) for ok in allowed):
        return False
    # ``from planner import verify`` records both "planner" and "planner.verify";
    # the bare package is fine when one of its names is an allowed module.
    return not any(ok.startswith(imp.module + ".") for ok in allowed)


def _fmt(imports: list[Import]) -> str:
    return "\n".join(f"{i.file}:{i.line}: imports {i.module}" for i in imports)


def test_the_packages_exist_and_are_read() -> None:
    files = {_rel(p) for p in _modules()}
    assert {"mission/cli.py", "mission/config.py", "mission/checks.py"} <= files
    assert any(i.module == "mission.config" for i in ALL_IMPORTS)


def test_import_arrows() -> None:
    wrong = [imp for imp in ALL_IMPORTS if _wrong_arrow(imp)]
    assert not wrong, "imports against planner -> mission <- link, sim alone:\n" + _fmt(wrong)


def test_mission_cli_is_the_only_mission_module_that_may_see_the_planner() -> None:
    # the exception is exactly planner.verify: planner.cells from mission/cli.py is wrong
    assert _wrong_arrow(Import("mission/cli.py", 1, "planner.cells"))
    assert not _wrong_arrow(Import("mission/cli.py", 1, "planner.verify"))
    assert _wrong_arrow(Import("mission/checks.py", 1, "planner.verify"))
    assert _wrong_arrow(Import("link/offboard.py", 1, "planner"))
    assert _wrong_arrow(Import("sim/vehicle.py", 1, "mission.config"))
    assert not _wrong_arrow(Import("planner/cli.py", 1, "scenes.church"))
    assert _wrong_arrow(Import("planner/poses.py", 1, "scenes.church"))
    assert _wrong_arrow(Import("scenes/church.py", 1, "sim.vehicle"))
    assert _wrong_arrow(Import("sim/vehicle.py", 1, "scenes.church"))
    # imaging reads the flight's outputs, never the flight client, planner or simulator
    assert not _wrong_arrow(Import("imaging/captures.py", 1, "mission.frames"))
    assert not _wrong_arrow(Import("imaging/church_render.py", 1, "scenes.church"))
    assert _wrong_arrow(Import("imaging/captures.py", 1, "sim.state_log"))
    assert _wrong_arrow(Import("imaging/register.py", 1, "planner.plane"))
    assert _wrong_arrow(Import("imaging/captures.py", 1, "link.flight"))
    assert _wrong_arrow(Import("mission/checks.py", 1, "imaging.pinhole"))


def test_relative_imports_are_resolved(tmp_path: Path) -> None:
    (tmp_path / "sim").mkdir()
    probe = tmp_path / "sim" / "probe.py"
    probe.write_text("from . import wire\nfrom ..mission import config\nimport planner.x\n")
    found = {i.module for i in _imports(probe, root=tmp_path)}
    assert {"sim", "sim.wire", "mission", "mission.config", "planner.x"} <= found


def test_pymavlink_stays_behind_the_wall() -> None:
    wrong = []
    for imp in ALL_IMPORTS:
        if not _is_under(imp.module, "pymavlink"):
            continue
        package = _package_of(imp.file)
        if package not in WIRE_PACKAGES or (package == "link"
                                            and imp.file not in WIRE_MODULES_IN_LINK):
            wrong.append(imp)
    assert not wrong, "pymavlink only in link/wire.py and sim/:\n" + _fmt(wrong)


def test_no_mavlink_constant_in_mission() -> None:
    wrong = []
    for path in (ROOT / "mission").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            name = (node.id if isinstance(node, ast.Name)
                    else node.attr if isinstance(node, ast.Attribute) else "")
            if name.startswith("MAV_"):
                wrong.append(f"{_rel(path)}:{node.lineno}: {name}")
    assert not wrong, "MAV_* constants belong in link/wire.py:\n" + "\n".join(wrong)


# -------------------------------------------------------------------------- docstrings


def _methods(cls: ast.ClassDef) -> dict[str, ast.AST]:
    return {item.name: item for item in cls.body
            if isinstance(item, ast.FunctionDef | ast.AsyncFunctionDef)}


def _inherited_docs(cls: ast.ClassDef, classes: dict[str, ast.ClassDef]) -> set[str]:
    """Methods documented in a base class of the same module (an override keeps the doc,
    as ``inspect.getdoc`` does)."""
    documented: set[str] = set()
    for base in cls.bases:
        parent = classes.get(base.id) if isinstance(base, ast.Name) else None
        if parent is None or parent is cls:
            continue
        documented |= {n for n, m in _methods(parent).items() if ast.get_docstring(m)}
        documented |= _inherited_docs(parent, classes)
    return documented


def _public_definitions(path: Path) -> list[tuple[str, ast.AST]]:
    """Module-level public functions and classes, and the public methods of those classes
    that neither have a docstring of their own nor override a documented one."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    kinds = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    found: list[tuple[str, ast.AST]] = []
    for node in tree.body:
        if not isinstance(node, kinds) or node.name.startswith("_"):
            continue
        found.append((node.name, node))
        if isinstance(node, ast.ClassDef):
            inherited = _inherited_docs(node, classes)
            found += [(f"{node.name}.{name}", item) for name, item in _methods(node).items()
                      if not name.startswith("_") and name not in inherited]
    return found


def _undocumented() -> list[str]:
    missing = []
    for path in _modules():
        for name, node in _public_definitions(path):
            if not ast.get_docstring(node):
                missing.append(f"{_rel(path)}:{node.lineno}: {name}")
    return missing


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_function_and_class_has_a_docstring(package: str) -> None:
    missing = [m for m in _undocumented() if m.startswith(package + "/")]
    assert not missing, "public definitions without a docstring:\n" + "\n".join(missing)


def test_the_docstring_check_can_fail(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text('def shown():\n    pass\n\ndef _hidden():\n    pass\n\n'
                     'class Thing:\n    """Doc."""\n\n    def act(self):\n        return 1\n\n'
                     '    def run(self):\n        """Run."""\n\n'
                     'class Other(Thing):\n    """Doc."""\n\n    def run(self):\n'
                     '        return 2\n')
    names = [n for n, node in _public_definitions(probe) if not ast.get_docstring(node)]
    assert names == ["shown", "Thing.act"]  # Other.run overrides a documented method
