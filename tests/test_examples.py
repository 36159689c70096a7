"""The examples and the site's pages made from them stay in step: every ``examples/*.py``
is a jupytext percent-format notebook with prose and code, CI runs every one (the Makefile's
``EXAMPLES``), and the site shows each one's committed full-size output. The pages generated
from the spec code (``docs/hooks/generated.py``) cover every spec kind and every shipped
spec. (CI executes the examples themselves: ``make examples`` in ``.ci/run``.)"""

import importlib.util
import os
import re
import tomllib

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# the docs extra (`make docs` installs it): CI's `make test` runs before it, so there the
# tests that read notebooks are skipped and `make docs` (which renders every example with
# the same function) and `make examples` stand in for them
def _jupytext():
    return pytest.importorskip("jupytext")


def _hook():
    path = os.path.join(ROOT, "docs", "hooks", "generated.py")
    spec = importlib.util.spec_from_file_location("generated_pages", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _examples() -> list[str]:
    return sorted(n[:-3] for n in os.listdir(os.path.join(ROOT, "examples")) if n.endswith(".py"))


def test_three_examples_each_a_percent_notebook_with_prose_and_code():
    jupytext = _jupytext()
    names = _examples()
    assert len(names) >= 3
    for name in names:
        notebook = jupytext.read(os.path.join(ROOT, "examples", f"{name}.py"))
        kinds = [cell.cell_type for cell in notebook.cells]
        assert kinds[0] == "markdown" and notebook.cells[0].source.startswith("# "), name
        assert kinds.count("code") >= 2, name
        assert "JAXQUAD_EXAMPLE_SMALL" in open(os.path.join(ROOT, "examples", f"{name}.py")).read()


def test_ci_runs_every_example_and_the_site_shows_each_ones_output():
    makefile = open(os.path.join(ROOT, "Makefile")).read()
    listed = re.search(r"^EXAMPLES := (.*)$", makefile, re.M).group(1).split()
    assert sorted(listed) == _examples()
    ci = open(os.path.join(ROOT, ".ci", "run")).read()
    assert "make examples" in ci and "make docs" in ci
    nav = open(os.path.join(ROOT, "mkdocs.yml")).read()
    for name in _examples():
        assert f"examples/{name}.md" in nav, name
        for ext in ("txt", "png"):
            path = os.path.join(ROOT, "docs", "examples", "output", f"{name}.{ext}")
            assert os.path.getsize(path) > 0, path


def test_an_example_page_holds_its_cells_in_order_and_its_committed_output(tmp_path):
    _jupytext()
    hook = _hook()
    (tmp_path / "examples" / "output").mkdir(parents=True)
    (tmp_path / "examples" / "output" / "demo.txt").write_text("printed 42\n")
    source = tmp_path / "demo.py"
    source.write_text(
        "# %% [markdown]\n# # Title\n#\n# Prose here.\n\n# %%\nx = 1\n\n"
        "# %% [markdown]\n# More prose.\n\n# %%\nprint(x + 41)\n"
    )
    hook.EXAMPLES = str(tmp_path)
    page = hook.example_page("demo", str(tmp_path))
    order = [page.index(s) for s in ("# Title", "x = 1", "More prose.", "print(x + 41)")]
    assert order == sorted(order)
    assert "```text\nprinted 42\n```" in page
    assert "![demo](output/demo.png)" in page


def test_rst_literal_blocks_and_roles_become_markdown():
    hook = _hook()
    md = hook.rst_to_md("Layout::\n\n    a = 1\n      b = 2\n\nThen :func:`x.y` and ``z``.")
    assert md.splitlines()[:5] == ["Layout:", "", "```toml", "a = 1", "  b = 2"]
    assert "Then `x.y` and `z`." in md
    assert hook.rst_to_md(":class:`~jaxquad.a.B`") == "`B`"


def test_every_shipped_spec_is_on_exactly_one_spec_kind_page():
    hook = _hook()
    kinds = ("sweep", "tune", "compare", "falsify")
    shown = [name for kind in kinds for name, _ in hook.shipped_specs(kind)]
    on_disk = sorted(n for n in os.listdir(os.path.join(ROOT, "sweeps")) if n.endswith(".toml"))
    assert sorted(shown) == on_disk
    assert hook.spec_kind(tomllib.loads("[tune]\nsteps = 1\n")) == "tune"
    assert hook.spec_kind(tomllib.loads("[box]\n")) == "falsify"
    assert hook.spec_kind(tomllib.loads("[compare]\n")) == "compare"
    assert hook.spec_kind(tomllib.loads("[grid]\n")) == "sweep"


def test_the_tuning_spec_page_lists_every_tune_key_with_its_default():
    from jaxquad.spec.tune_options import TUNE_DEFAULTS

    page = _hook().tune_page()
    for key in TUNE_DEFAULTS:
        assert f"| `{key}` |" in page, key
    assert "| `method` | `'sep-cmaes'` |" in page
