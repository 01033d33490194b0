"""A regular install: build the wheel, install it into a fresh virtual environment,
and from another folder run the README's quick start, a bundled clip by name and
the demo panel — on the wheel's collabviz, not this checkout's.

The venv sees the running environment's site-packages (a ``.pth`` file listing them,
see ``inherit_site_packages``) so the dependencies are not downloaded again; the wheel
is installed with ``--no-deps --no-index`` and built with ``--no-build-isolation``: no
network at all.
"""

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import ROOT

SOURCES = ("pyproject.toml", "README.md", "collabviz", "pipeline", "sample_clips")


def can_build_wheels() -> bool:
    import setuptools
    version = tuple(int(x) for x in setuptools.__version__.split(".")[:2])
    return version >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    if not can_build_wheels():
        pytest.skip("building a wheel offline needs setuptools>=70.1 or the wheel package (the test extra)")
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in SOURCES:  # a copy: the build's build/ and *.egg-info stay out of the checkout
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns(
                "__pycache__", ".collabviz-cache", "*.rrd"))
        else:
            shutil.copy(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q", "-w",
                    str(base / "dist"), str(src)], check=True, capture_output=True, timeout=300)
    wheel = next((base / "dist").glob("collabviz-*.whl"))
    env = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True, timeout=120)
    python = env / "bin" / "python"
    # --ignore-installed: an editable install of this checkout (its collabviz.egg-info in the
    # current folder, or its dist-info in the inherited site-packages) must not pass for the wheel
    subprocess.run([*pip, "--python", str(python), "install", "--no-deps", "--no-index", "--ignore-installed",
                    "-q", str(wheel)], check=True, capture_output=True, timeout=300, cwd=base, env=clean_env())
    inherit_site_packages(python)
    elsewhere = base / "elsewhere"
    elsewhere.mkdir()
    return python, elsewhere, wheel


def running_site_packages() -> list[str]:
    """The folders this environment installs packages into: in a virtual environment its
    own site-packages (and the base interpreter's only if it was made with
    ``--system-site-packages``), else the interpreter's; then the user's, if enabled."""
    import site
    folders = list(site.getsitepackages())
    if site.ENABLE_USER_SITE:
        folders.append(site.getusersitepackages())
    return [f for f in folders if Path(f).is_dir()]


def inherit_site_packages(python: Path) -> None:
    """Let the venv at ``python`` import what the running environment has installed.

    ``venv --system-site-packages`` is no good here: run from inside a virtual environment
    it inherits the *base* interpreter's packages, not that environment's. A ``.pth`` file
    of plain folder names appends the running environment's site-packages to the venv's
    ``sys.path``, after the venv's own, so the wheel's collabviz comes first; being plain
    names (not ``site.addsitedir``), their own ``.pth`` files are not run, so an editable
    install of this checkout's collabviz stays out.
    """
    r = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                       capture_output=True, text=True, check=True, timeout=60)
    target = Path(r.stdout.strip())
    (target / "_running_environment.pth").write_text("".join(f"{f}\n" for f in running_site_packages()))


def in_venv(venv, *args, timeout=240):
    python, elsewhere, _ = venv
    return subprocess.run([str(python.parent / "collabviz"), *map(str, args)], capture_output=True, text=True,
                          cwd=elsewhere, env=clean_env(), timeout=timeout)


def clean_env() -> dict[str, str]:
    """This environment without PYTHONPATH: the venv must not import this checkout."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def test_the_wheel_carries_the_sample_clips(venv):
    import zipfile
    names = zipfile.ZipFile(venv[2]).namelist()
    clips = sorted({n.split("/")[2] for n in names if n.startswith("collabviz/sample_clips/") and n.count("/") == 3})
    assert len(clips) == 12 and "l-not-touching-the-bowl" in clips
    assert "collabviz/sample_clips/c-hold-pot-for-stir/video.mp4" in names
    assert "pipeline/grammars/__init__.py" in names and "pipeline/data/action_table.json" in names


def test_the_installed_collabviz_is_the_wheels(venv):
    python, elsewhere, _ = venv
    r = subprocess.run([str(python), "-c", "import collabviz, pipeline; print(collabviz.__file__); "
                        "print(pipeline.__file__)"], capture_output=True, text=True, cwd=elsewhere, env=clean_env(),
                       check=True)
    prefix = str(python.parent.parent)
    assert all(line.startswith(prefix) for line in r.stdout.split()), r.stdout


def test_quick_start_eval_from_another_folder(venv):
    r = in_venv(venv, "eval", "sample_clips", "--out", "report")
    assert r.returncode == 0, r.stderr
    assert "10/12 clips correct" in r.stdout
    report = json.loads((venv[1] / "report" / "eval.json").read_text())
    assert (report["total"], report["correct"]) == (12, 10)


def test_run_on_a_bundled_clip_by_name(venv):
    r = in_venv(venv, "run", "c-hold-pot-for-stir", "--rrd", "c.rrd")
    assert r.returncode == 0, r.stderr
    assert "Action Stir(spoon, pot)" in r.stdout and "truth: correct" in r.stdout
    from rerun.chunk import RrdReader
    assert "/scene/video" in RrdReader(str(venv[1] / "c.rrd")).store().summary()
    r = in_venv(venv, "run", "sample_clips/quickstart.json", "--quiet", "--json", "-")
    assert r.returncode == 0 and json.loads(r.stdout)["format"] == "collabviz.result"


def test_sweep_and_batch_resolve_bundled_names(venv):
    r = in_venv(venv, "sweep", "sample_clips", "--param", "k1", "--values", "7")
    assert r.returncode == 0 and "10/12" in r.stdout, r.stderr
    r = in_venv(venv, "batch", "c-hold-pot-for-stir", "--out", "b", "--workers", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert json.loads((venv[1] / "b" / "summary.json").read_text())["inputs"][0]["status"] == "ok"


def test_demo_serves_the_bundled_clip(venv):
    from collabviz.viewer import free_port
    python, elsewhere, _ = venv
    port = free_port()
    p = subprocess.Popen([str(python.parent / "collabviz"), "demo", "--no-browser", "--port", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=elsewhere, env=clean_env())
    try:
        deadline = time.monotonic() + 120
        line = ""
        while not line.startswith("collabviz: open ") and time.monotonic() < deadline:
            line = p.stdout.readline()
            assert line or p.poll() is None, p.stderr.read()
        url = line.split()[-1]                      # the one address, with this run's secret
        assert url.startswith(f"http://127.0.0.1:{port}/?token=")
        with urllib.request.urlopen(url.replace("/?", "/state.json?"), timeout=10) as response:
            assert response.status == 200 and json.loads(response.read())["generation"] >= 0
    finally:
        p.send_signal(signal.SIGTERM)
        try:
            _, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
    assert p.returncode == 0, err[-3000:]


def test_every_package_folder_is_in_the_wheel():
    import tomllib
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {".".join(p.parent.relative_to(ROOT).parts) for top in ("pipeline", "collabviz")
               for p in (ROOT / top).rglob("__init__.py")}
    assert folders <= listed
