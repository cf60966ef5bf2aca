"""The documentation: the site builds with `mkdocs build --strict` (offline; a broken link or a missing page fails
it), the repository files the pages link to reach the site, and the README is a front page (at most 200 lines, the
two commands as CI runs them, a 3-D example that loads)."""

import os
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import jsonschema
import pytest

from pinavoid.scenarios import build_simulation, scenario_from_dict
from pinavoid.scenarios.json_schema import json_schema

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
HOOK = ROOT / "docs" / "hooks" / "repository.py"

#: the README's two commands, character for character (.ci/run runs the second one)
RUN = """```bash
# set up and run the main job on the built-in default scenario (paper-fig2, force strategy)
python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/pinavoid run
```"""
TEST = """```bash
# set up and run the whole test suite (this is what CI runs, see .ci/run); Debian's chromium, for the browser
# tests, comes from apt (as root; Playwright drives it and downloads no browser of its own)
(command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)) && python3 -m venv .venv && .venv/bin/pip install -q -e ".[test]" && .venv/bin/python -m pytest
```"""  # noqa: E501

REPRODUCIBLE = (
    "Identical results (a sweep point and `pinavoid run`, on any worker) are promised on the same machine and "
    "library build; on another CPU or with other BLAS/LAPACK builds the figures agree to round-off."
)


def mkdocs(config: Path, site: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")  # (Material's notice about its successor, printed each build)
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip


def test_the_site_builds_strict(tmp_path):
    site = tmp_path / "site"
    proc = mkdocs(ROOT / "mkdocs.yml", site)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "WARNING" not in proc.stderr, proc.stderr
    # the notebooks, the changelog and the linked repository files come from outside docs/ (the hook)
    for name in ("01_paper_reproduction", "05_your_robot", "06_dynamic_world"):
        page = (site / "notebooks" / f"{name}.html").read_text()
        assert "language-python" in page or "highlight" in page
    assert "Unreleased" in (site / "changelog.html").read_text()
    assert (site / "repository" / "examples" / "mujoco_loop.py").is_file()
    assert 'href="notebooks/05_your_robot.html"' in (site / "your-robot.html").read_text().replace("../", "")
    # the API reference is rendered from the docstrings, the scenario reference from its page
    api = (site / "api.html").read_text()
    assert "AvoidanceController" in api and "Joint torques" in api
    assert "critical distance" in (site / "scenario-reference.html").read_text()
    # the files commands write under docs/ have a place in the site
    for path in ("compare/paper-fig2/comparison.html", "sweeps/narrow-passage-Kn-Ks/sweep.html", "results.html",
                 "img/viewer.png", "compare/panda-fold/self_clearance.png"):  # fmt: skip
        assert (site / path).is_file(), path


def _project(tmp_path: Path, page: str) -> Path:
    """A small site with the hook, its repository at ``tmp_path``: CHANGELOG.md, a notebook, a script."""
    (tmp_path / "docs").mkdir(parents=True)
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "CHANGELOG.md").write_text("# Changelog\n")
    (tmp_path / "notebooks" / "01_demo.ipynb").write_text(
        '{"cells": [{"cell_type": "markdown", "source": ["# Demo"]}, {"cell_type": "code", "source": ["x = 1"]}]}'
    )
    (tmp_path / "script.py").write_text("print('hi')\n")
    (tmp_path / "docs" / "index.md").write_text(page)
    config = tmp_path / "mkdocs.yml"
    config.write_text(
        textwrap.dedent(f"""\
        site_name: t
        hooks: [{HOOK}]
        validation: {{omitted_files: warn, absolute_links: warn, unrecognized_links: warn, anchors: warn}}
        nav: [index.md, notebooks/01_demo.md, changelog.md]
    """)
    )
    return config


def test_links_to_repository_files_reach_the_site_and_a_broken_one_fails(tmp_path):
    good = "[notebook](../notebooks/01_demo.ipynb) [log](../CHANGELOG.md#changelog) [code](../script.py)\n"
    config = _project(tmp_path / "good", good)
    proc = mkdocs(config, tmp_path / "good-site")
    assert proc.returncode == 0, proc.stderr
    html = (tmp_path / "good-site" / "index.html").read_text()
    assert 'href="notebooks/01_demo/"' in html or 'href="notebooks/01_demo.html"' in html
    assert "changelog" in html and "repository/script.py" in html
    assert "x = 1" in (tmp_path / "good-site" / "notebooks" / "01_demo" / "index.html").read_text()
    for broken in ("[gone](../nowhere.py)\n", "[gone](missing.md)\n", "[anchor](../CHANGELOG.md#no-such-heading)\n"):
        config = _project(tmp_path / str(abs(hash(broken))), good + broken)
        proc = mkdocs(config, tmp_path / "bad-site")
        assert proc.returncode != 0, broken
        assert "WARNING" in proc.stderr, broken


def test_the_readme_is_a_front_page():
    assert len(README.splitlines()) <= 200
    assert RUN in README and TEST in README
    command = TEST.splitlines()[-2]
    assert command in (ROOT / ".ci" / "run").read_text()  # CI runs exactly the README's test command
    assert README[: README.index(RUN)].count("\n") < 40  # near the top
    assert README.index(TEST) < README.index("## A 3-D example")
    assert REPRODUCIBLE in README.replace("\n", " ")
    assert REPRODUCIBLE in (ROOT / "docs" / "sweeps.md").read_text().replace("\n", " ")
    # every link into the docs points to a file that exists
    for target in re.findall(r"\]\(((?:docs/|CHANGELOG)[^)#]*)", README):
        assert (ROOT / target).is_file(), target


def test_the_readme_3d_example_loads():
    block = re.search(r"## A 3-D example.*?```toml\n(.*?)```", README, re.S)
    assert block is not None
    document = tomllib.loads(block.group(1))
    jsonschema.validate(document, json_schema())
    scenario = scenario_from_dict(document)
    assert scenario.config["robot"]["model"] == "panda"
    sim = build_simulation(scenario)
    assert sim.distances.robot.nv == 7 and len(sim.distances.obstacles) == 2


@pytest.mark.parametrize("page", sorted(p.name for p in (ROOT / "docs").glob("*.md")))
def test_every_page_is_in_the_nav(page):
    assert page in (ROOT / "mkdocs.yml").read_text()
