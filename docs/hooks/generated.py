"""MkDocs hook: the pages generated from the code, so that they cannot drift from it.

* ``specs/<kind>.md``, one per spec kind (sweep, tune, compare, falsify): the module
  docstring that is the kind's reference, its keys and defaults read from the spec code's
  constants (``TOP_KEYS``, ``TUNE_DEFAULTS``, ``FALSIFY_DEFAULTS``, ...), the option
  classes rendered by mkdocstrings, and every shipped spec of that kind under ``sweeps/``.
* ``specs/keys.md``: every settable dotted key (``jaxquad keys``' table).
* ``reports/<...>.png``: the committed study figures the pages show (the site's copy of
  ``reports/sweeps/quick/heatmap_z_ISE.png`` is that file, never a second one).
* ``examples/<name>.md``, one per ``examples/*.py`` (jupytext percent format): its
  markdown cells as prose, its code cells as code, then what it printed and drew when it
  was last run at full size (``docs/examples/output/<name>.txt`` and ``<name>.png``, written
  by ``make examples EXAMPLES_SMALL=0 EXAMPLES_OUT=docs/examples/output``).

The pages exist only in the build (``File.generated``); nothing is written into docs/.
"""

from __future__ import annotations

import enum
import importlib
import os
import re
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLES = os.path.join(ROOT, "examples")
OUTPUT = "examples/output"  # under docs/: the examples' committed full-size output


# --- RST-flavoured docstrings to Markdown -----------------------------------------------

_ROLE = re.compile(r":(?:func|mod|class|meth|data|attr|obj|exc):`~?([^`]+)`")


def _role(match: re.Match) -> str:
    name = match.group(1)
    if match.group(0).startswith((":func:`~", ":class:`~", ":meth:`~", ":data:`~", ":mod:`~")):
        name = name.rsplit(".", 1)[-1]
    return f"`{name}`"


def rst_to_md(text: str, language: str = "toml") -> str:
    """A docstring as Markdown: roles and double backquotes as code, and each ``::``
    literal block (the indented lines after a line ending in ``::``) as a fenced block."""
    text = _ROLE.sub(_role, text).replace("``", "`")
    out, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        line = lines[i]
        if line.rstrip().endswith("::"):
            out.append(line.rstrip()[:-2].rstrip() + ":" if line.strip() != "::" else "")
            i += 1
            while i < len(lines) and not lines[i].strip():
                i += 1
            block = []
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith("    ")):
                block.append(lines[i][4:])
                i += 1
            while block and not block[-1].strip():
                block.pop()
            out += ["", f"```{language}", *block, "```", ""]
            continue
        out.append(line)
        i += 1
    return "\n".join(out)


def _doc(module: str) -> str:
    return rst_to_md(importlib.import_module(module).__doc__ or "")


def _table(header: tuple, rows) -> str:
    def cell(x) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _code_list(names) -> str:
    return ", ".join(f"`{n}`" for n in names)


def _shown(value) -> str:
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, tuple):
        value = list(value)
    return f"`{value!r}`" if value is not None else "none"


# --- the spec kinds ---------------------------------------------------------------------


def spec_kind(raw: dict) -> str:
    """Which kind of spec a TOML mapping is, by the table that only that kind has."""
    for table, kind in (("compare", "compare"), ("falsify", "falsify"), ("box", "falsify")):
        if table in raw:
            return kind
    return "tune" if "tune" in raw else "sweep"


def shipped_specs(kind: str) -> list[tuple[str, str]]:
    """The specs of ``kind`` under ``sweeps/``: (file name, TOML text), sorted by name."""
    folder = os.path.join(ROOT, "sweeps")
    texts = {
        name: open(os.path.join(folder, name), encoding="utf-8").read()
        for name in sorted(os.listdir(folder))
        if name.endswith(".toml")
    }
    raws = {name: tomllib.loads(text) for name, text in texts.items()}
    # a comparison's tuning spec (its [compare] tune) says how to tune, on the comparison's
    # plants: it belongs to the comparison's page
    of_comparisons = {raw["compare"].get("tune") for raw in raws.values() if "compare" in raw}
    return [
        (name, texts[name])
        for name, raw in raws.items()
        if ("compare" if name in of_comparisons else spec_kind(raw)) == kind
    ]


def _shipped_section(kind: str) -> str:
    specs = shipped_specs(kind)
    if not specs:
        return ""
    parts = [f"## Shipped specs of this kind ({len(specs)})", ""]
    for name, text in specs:
        parts += [f'??? example "sweeps/{name}"', "", "    ```toml"]
        parts += [f"    {line}".rstrip() for line in text.splitlines()]
        parts += ["    ```", ""]
    return "\n".join(parts)


def sweep_page() -> str:
    from jaxquad.spec import report_options, sections
    from jaxquad.spec.distributions import DISTRIBUTIONS
    from jaxquad.spec.values import STATIC_AXES

    top = sorted(sections.TOP_KEYS - set(sections.SETTINGS_KEYS) - {"fixed", "grid"})
    body = [
        "# Sweep specs",
        "",
        "Generated from `jaxquad/spec/sweep.py` and the constants of `jaxquad/spec/`; every "
        "key a sweep spec may hold is listed here (a key not listed is refused, naming it).",
        "",
        _doc("jaxquad.spec.sweep"),
        "",
        "## Every key",
        "",
        _table(
            ("where", "keys"),
            [
                ("top level: settings", _code_list(sections.SETTINGS_KEYS)),
                ("top level: the study", _code_list(top)),
                ("`[fixed]`, `[grid]`", "any settable dotted key ([Settable keys](keys.md))"),
                ("`[grid]`, static axes", _code_list(sorted(STATIC_AXES))),
                ("`[montecarlo]`", _code_list(sorted(sections.MC_KEYS))),
                ("`[montecarlo] sampler`", _code_list(sections.SAMPLERS)),
                (
                    "`[montecarlo.fields]` distributions",
                    "; ".join(f"`{d}`: {_code_list(p)}" for d, p in DISTRIBUTIONS.items())
                    + "; each may add `relative = true`",
                ),
                ("`[report]`", _code_list(sorted(report_options.REPORT_KEYS))),
                ("`[report] statistic`", _code_list(report_options.STATISTICS)),
                ("`[report] replay`", f"0 .. {report_options.MAX_REPLAY}"),
                ("`[montecarlo] samples`", f"1 .. {sections.MAX_SAMPLES:,}"),
            ],
        ),
        "",
        "## The sections' parsers",
        "",
        _doc("jaxquad.spec.sections"),
        "",
        "::: jaxquad.spec.report_options.ReportOptions",
        "    options:",
        "      show_root_full_path: false",
        "      members: false",
        "",
        _shipped_section("sweep"),
    ]
    return "\n".join(body)


def tune_page() -> str:
    from jaxquad.spec.tune import TERMS
    from jaxquad.spec.tune_options import ADVERSARY_DEFAULTS, TUNE_DEFAULTS, Method

    body = [
        "# Tuning specs",
        "",
        "Generated from `jaxquad/spec/tune.py` and `jaxquad/spec/tune_options.py`. A tuning "
        "spec is a [sweep spec](sweep.md) (its `[montecarlo]` the training plants) plus the "
        "tables below.",
        "",
        _doc("jaxquad.spec.tune"),
        "",
        "## `[tune]`: every key and its default",
        "",
        _table(("key", "default"), [(f"`{k}`", _shown(v)) for k, v in TUNE_DEFAULTS.items()]),
        "",
        "`[tune] adversary` (min-max tuning) keys and defaults: "
        + ", ".join(f"`{k}` = {_shown(v)}" for k, v in ADVERSARY_DEFAULTS.items())
        + ".",
        "",
        "`[objective.<ch>]` terms: " + _code_list(TERMS) + ".",
        "",
        "## `[tune] method`",
        "",
        f"One of {_code_list(m.value for m in Method)}:",
        "",
        "::: jaxquad.spec.tune_options.Method",
        "    options:",
        "      show_root_full_path: false",
        "",
        "## What each key means",
        "",
        "::: jaxquad.spec.tune_options.TuneOptions",
        "    options:",
        "      show_root_full_path: false",
        "      members: false",
        "",
        "::: jaxquad.spec.tune_options.Adversary",
        "    options:",
        "      show_root_full_path: false",
        "      members: false",
        "",
        "## Run flags",
        "",
        _doc("jaxquad.spec.tune_run"),
        "",
        _shipped_section("tune"),
    ]
    return "\n".join(body)


def compare_page() -> str:
    from jaxquad.studies.compare import COMPARE_FILES, COMPARE_KEYS, TUNING_KEYS, TUNING_MC_KEYS

    body = [
        "# Comparison specs",
        "",
        "Generated from `jaxquad/studies/compare.py`. Run with `jaxquad compare` "
        "([Which controller?](../compare.md)).",
        "",
        _doc("jaxquad.studies.compare"),
        "",
        "## Every key",
        "",
        f"`[compare]`: {_code_list(COMPARE_KEYS)}; the rest as in a [sweep spec](sweep.md) "
        "without `[grid]`. Its tuning spec (`[compare] tune`), a [tuning spec](tune.md) that "
        f"gives only {_code_list(TUNING_KEYS)} (`[montecarlo]`: "
        f"{_code_list(TUNING_MC_KEYS)}).",
        "",
        f"What `OUT` holds besides `tuned/` and `flights/`: {_code_list(COMPARE_FILES)}.",
        "",
        _shipped_section("compare"),
    ]
    return "\n".join(body)


def falsify_page() -> str:
    from jaxquad.studies.falsify_spec import FALSIFY_DEFAULTS, MAX_BUDGET, METHODS

    body = [
        "# Falsification specs",
        "",
        "Generated from `jaxquad/studies/falsify_spec.py`. Run with `jaxquad falsify` "
        "([Worst cases and certificates](../falsify.md)).",
        "",
        _doc("jaxquad.studies.falsify_spec"),
        "",
        "## `[falsify]`: every key and its default",
        "",
        _table(("key", "default"), [(f"`{k}`", _shown(v)) for k, v in FALSIFY_DEFAULTS.items()]),
        "",
        f"`budget` is at most {MAX_BUDGET:,} rollouts. Methods: {_code_list(METHODS)}.",
        "",
        _shipped_section("falsify"),
    ]
    return "\n".join(body)


def keys_page() -> str:
    from jaxquad.physics.keys import describe_keys
    from jaxquad.sim.settings_keys import describe_settings

    def rows(frame):
        return [
            (f"`{r.key}`", r.default, r.unit, r.allowed, r.meaning)
            for r in frame.itertuples(index=False)
        ]

    header = ("key", "default", "unit", "allowed", "meaning")
    leaves = describe_keys()
    return "\n".join(
        [
            "# Settable keys",
            "",
            "Generated from `jaxquad keys`' tables (`jaxquad.physics.keys.describe_keys`, "
            "`jaxquad.sim.settings_keys.describe_settings`): the defaults are the `paper` "
            "vehicle's (`jaxquad keys --vehicle NAME` shows a preset's). Every key works in "
            "`--set KEY=VALUE`, `[fixed]`, `[grid]` and `[montecarlo.fields]`.",
            "",
            "## Settings and static axes",
            "",
            _table(header, rows(describe_settings())),
            "",
            f"## Leaves of the parameter tree ({len(leaves)})",
            "",
            _table(header, rows(leaves)),
            "",
        ]
    )


SPEC_PAGES = {
    "specs/sweep.md": sweep_page,
    "specs/tune.md": tune_page,
    "specs/compare.md": compare_page,
    "specs/falsify.md": falsify_page,
    "specs/keys.md": keys_page,
}


# --- the examples -----------------------------------------------------------------------


def example_names() -> list[str]:
    """The examples' names: ``examples/<name>.py``, sorted."""
    return sorted(n[:-3] for n in os.listdir(EXAMPLES) if n.endswith(".py"))


def example_page(name: str, docs_dir: str) -> str:
    """An example as a page: its cells in order, then its committed output."""
    import jupytext

    notebook = jupytext.read(os.path.join(EXAMPLES, f"{name}.py"))
    parts = []
    for cell in notebook.cells:
        if cell.cell_type == "markdown":
            parts.append(cell.source)
        elif cell.source.strip():
            parts.append(f"```python\n{cell.source}\n```")
    parts += [
        "## Output",
        "",
        f"Run as `python examples/{name}.py` (the full size below; "
        "`JAXQUAD_EXAMPLE_SMALL=1`: the small one CI runs). It printed:",
    ]
    text = os.path.join(docs_dir, OUTPUT, f"{name}.txt")
    printed = open(text, encoding="utf-8").read().rstrip() if os.path.isfile(text) else ""
    parts.append(f"```text\n{printed}\n```")
    parts.append(f"![{name}](output/{name}.png)")
    return "\n\n".join(parts) + "\n"


# --- the committed figures -------------------------------------------------------------

#: Figures of committed studies that pages show, by their path in the repository (and in
#: the site).
FIGURES = (
    "reports/sweeps/quick/heatmap_z_ISE.png",
    "reports/sweeps/quick/failure_map.png",
)


# --- the hook ---------------------------------------------------------------------------


def on_files(files, config):
    """Add the generated pages to the build."""
    from mkdocs.structure.files import File  # here: the page functions need no mkdocs

    for uri, page in SPEC_PAGES.items():
        files.append(File.generated(config, uri, content=page()))
    for path in FIGURES:
        with open(os.path.join(ROOT, path), "rb") as figure:
            files.append(File.generated(config, path, content=figure.read()))
    for name in example_names():
        content = example_page(name, config["docs_dir"])
        files.append(File.generated(config, f"examples/{name}.md", content=content))
    return files


__all__ = ["on_files", "rst_to_md", "spec_kind", "shipped_specs", "example_names"]
