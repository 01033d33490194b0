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
