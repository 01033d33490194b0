"""The layout rules of the code: imports point down, commands load what they use."""

import ast
import json
import subprocess
import sys

from conftest import ROOT

HEAVY = ("rerun", "viser", "cv2", "av", "onnxruntime", "torch")


def imported_modules(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the file's package
                package = path.relative_to(ROOT).with_suffix("").parts[:-node.level]
                base = ".".join([*package, *([base] if base else [])])
            yield base
            yield from (f"{base}.{a.name}" for a in node.names)


def test_nothing_imports_back_from_the_command_line():
    offenders = [str(p.relative_to(ROOT)) for p in [*(ROOT / "collabviz").rglob("*.py"), *(ROOT / "pipeline").rglob("*.py")]
                 if p.name not in ("cli.py", "__main__.py")
                 and any(m == "collabviz.cli" or m.startswith("collabviz.cli.") for m in imported_modules(p))]
    assert offenders == []


def test_the_pipeline_never_imports_a_viewer_or_the_tool():
    offenders = {str(p.relative_to(ROOT)): m for p in (ROOT / "pipeline").rglob("*.py")
                 for m in imported_modules(p) if m.split(".")[0] in ("rerun", "viser", "collabviz")}
    assert offenders == {}


def test_run_without_rrd_loads_no_viewer_or_video_library():
    code = ("import sys, json; from collabviz.cli import main; "
            "main(['run', 'sample_clips/quickstart.json', '--quiet']); "
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_grammar_choices_come_from_the_registry():
    from pipeline import Params
    from pipeline import params as params_mod
    from pipeline.grammars import REGISTRY
    (field,) = [f for f in params_mod.fields() if f.name == "grammar"]
    assert field.metadata["choices"] == ("auto", *REGISTRY) and set(REGISTRY) == {"collab", "yang"}
    assert Params(grammar="yang").grammar == "yang"


def test_ci_runs_exactly_the_readmes_test_line():
    """The quick start's second line is what .ci/run runs; the slow marker it can leave
    out is registered (pyproject.toml) and checked (--strict-markers)."""
    import re
    import tomllib
    readme = (ROOT / "README.md").read_text()
    quick = re.search(r"## Quick start\n\n```\n(.*?)\n```", readme, re.S).group(1).splitlines()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()
    assert len(quick) == 2 and ci[-1] == quick[1] == "python -m pytest -q"
    assert "pip install -q -e '.[test]'" in ci[-2]
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert any(m.startswith("slow:") for m in config["markers"]) and "--strict-markers" in config["addopts"]


PRIVATE_LIBRARIES = ("rerun", "rerun_bindings", "viser", "websockets")


def private_library_uses(path):
    """Where ``path`` reaches into rerun's, viser's or websockets' private API: an
    attribute ``_x`` on a name imported from them, or an import of a private module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    from_library: set[str] = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in PRIVATE_LIBRARIES:
                    from_library.add((a.asname or a.name).split(".")[0])
                    if a.name == "rerun_bindings" or any(p.startswith("_") for p in a.name.split(".")):
                        found.append(f"{node.lineno}: import {a.name}")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PRIVATE_LIBRARIES:
            if any(p.startswith("_") for p in node.module.split(".")) or node.module.startswith("viser.infra"):
                found.append(f"{node.lineno}: from {node.module}")
            for a in node.names:
                from_library.add(a.asname or a.name)
                if a.name.startswith("_"):
                    found.append(f"{node.lineno}: from {node.module} import {a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in from_library:
                found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_private_library_apis_are_used_only_in_compat():
    offenders = {str(p.relative_to(ROOT)): uses for p in [*(ROOT / "collabviz").rglob("*.py"),
                                                          *(ROOT / "pipeline").rglob("*.py")]
                 if "compat" not in p.relative_to(ROOT).parts and (uses := private_library_uses(p))}
    assert offenders == {}
    assert private_library_uses(ROOT / "collabviz" / "compat" / "rerun.py")      # the rule sees them there


# --- runtime import cycles: every import counts, module-level or deferred in a function ----------

def module_name(path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def runtime_imports(path, known: set[str]):
    """The modules of ``known`` that ``path`` imports when it runs: every ``import``
    in the file (at the top or inside a function: a deferred import is still a
    cycle at run time), but those under ``if TYPE_CHECKING:``. ``from package import
    name`` is an import of ``package.name`` when that is a module, else of ``package``;
    ``import_module(f"{__name__}.…")`` in a package (a registry) imports each of its modules."""
    tree = ast.parse(path.read_text(), filename=str(path))
    typing_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            typing_only.update(id(n) for child in node.body for n in ast.walk(child))
    package = module_name(path).split(".") if path.name == "__init__.py" else module_name(path).split(".")[:-1]
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[: len(package) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            for a in node.names:
                if f"{base}.{a.name}" in known:
                    yield f"{base}.{a.name}"
                elif base in known:
                    yield base
        elif (isinstance(node, ast.Call) and ast.unparse(node.func).endswith("import_module") and node.args
              and ast.unparse(node.args[0]).startswith("f'{__name__}.")):
            here = module_name(path)
            yield from (m for m in known if m.rsplit(".", 1)[0] == here)


def import_graph() -> dict[str, set[str]]:
    files = [*(ROOT / "collabviz").rglob("*.py"), *(ROOT / "pipeline").rglob("*.py")]
    known = {module_name(p) for p in files}
    return {module_name(p): set(runtime_imports(p, known)) - {module_name(p)} for p in files}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each strongly connected group of more than one module (Tarjan), sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_no_runtime_import_cycles():
    assert import_cycles(import_graph()) == []
    # the rule sees a cycle made of deferred imports
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


# --- what a recording shows is passed in: no state at module level in the modules that build it ---

RECORDING_MODULES = ("collabviz/recording.py", "collabviz/layout.py", "collabviz/views")
#: the layers above a recording, which hold a session's state
STATEFUL = ("collabviz.bands", "collabviz.session", "collabviz.panel", "collabviz.app", "collabviz.window")
MUTABLE_CALLS = {"dict", "list", "set", "defaultdict", "OrderedDict", "deque", "Counter", "WeakValueDictionary"}


def module_state(path) -> list[str]:
    """Where ``path`` keeps state at module level a recording could read (a mutable
    container, a ``global`` statement, a cache decorator) or imports a stateful layer."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in tree.body:
        value = node.value if isinstance(node, (ast.Assign, ast.AnnAssign)) else None
        if isinstance(value, (ast.Dict, ast.List, ast.Set, ast.DictComp, ast.ListComp, ast.SetComp)) or (
                isinstance(value, ast.Call) and ast.unparse(value.func).split(".")[-1] in MUTABLE_CALLS):
            found.append(f"{node.lineno}: {ast.unparse(node)[:60]}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Global):
            found.append(f"{node.lineno}: global {', '.join(node.names)}")
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for d in node.decorator_list:
                if any(c in ast.unparse(d) for c in ("cache", "lru_cache", "memo")):
                    found.append(f"{node.lineno}: @{ast.unparse(d)} {node.name}")
    known = {module_name(p) for p in (ROOT / "collabviz").rglob("*.py")}
    found += [f"imports {m}" for m in runtime_imports(path, known) if m.startswith(STATEFUL)]
    return found


def recording_files():
    for name in RECORDING_MODULES:
        p = ROOT / name
        yield from (sorted(p.rglob("*.py")) if p.is_dir() else [p])


def test_recordings_read_no_module_state():
    offenders = {str(p.relative_to(ROOT)): s for p in recording_files() if (s := module_state(p))}
    assert offenders == {}
    assert len(list(recording_files())) > 10      # the views are where the rule looks
