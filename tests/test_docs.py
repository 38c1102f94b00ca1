"""The docs say what the code does: docs/cli.md's option tables against the commands'
argparse parsers, and every cited doc section exists.

Both checks are mechanical, so they can be re-run after any change to a command or a
doc (``pytest -n 0 tests/test_docs.py``); neither imports JAX's compiled programs.

Option tables (docs/cli.md).  Each command's section ("## `python -m mjx_gait.CMD`")
has a table whose first column names the options (``--friction F``, ``--friction``,
``--restitution``; ``--method a|b|c`` lists the choices) and, where there is one, a
``default`` column.  Checked both ways: every parser option is in the table, every
option in the table is in the parser, the listed choices are the parser's, and each
documented default is the value the command runs with: the parser's default, else
(the annealing commands' options default to None, so that "given" can be told from a
default) the command's config defaults (``search.DEFAULTS`` with the iteration count
resolved for ``sa``, ``robust.config()`` for ``robust``), else the parser help's
"(default X)".  A default cell may add words after the value in parentheses; a
row of n options gives n values separated by ", ".  ``robust`` takes every option of
``sa`` (docs/cli.md says so): its table is the ``sa`` table with its own rows over it.

Citations.  README.md, docs/*.md, the notebooks and every ``.py`` file of the package,
the benchmarks and the tests are scanned for ``x.md#anchor`` (markdown links and plain
text; GitHub's anchor rule), ``docs/x.md "Section"`` and ``README "Section"`` (a
quoted heading, or the start of one).  The file must exist and so must the heading.
"""

from __future__ import annotations

import importlib
import json
import pathlib
import re
from unittest import mock

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
CLI_MD = ROOT / "docs" / "cli.md"
COMMANDS = ("sa", "robust", "sensitivity", "export", "video", "calibrate")
INHERITS = {"robust": "sa"}  # docs/cli.md: "It takes every option of `sa` above"


# ----------------------------------------------------------------- the parsers


class _Captured(Exception):
    pass


def parser_of(command: str):
    """The parser that ``python -m mjx_gait.CMD`` builds, taken at its first
    ``parse_args`` (``main`` stops there: nothing after it runs)."""
    from mjx_gait import cli

    module = importlib.import_module(f"mjx_gait.cli.{command}")

    def capture(self, *args, **kwargs):
        raise _Captured(self)

    with mock.patch.object(cli.ArgParser, "parse_args", capture):
        try:
            module.main([])
        except _Captured as got:
            return got.args[0]
    raise AssertionError(f"mjx_gait.cli.{command}.main built no cli.ArgParser")


def config_defaults(command: str) -> dict:
    """What an annealing command runs with for each option left out."""
    if command == "sa":
        from mjx_gait import search

        return search.resolve_iterations(dict(search.DEFAULTS))
    if command == "robust":
        from mjx_gait import robust

        return robust.config()
    return {}


def parser_options(command: str) -> dict:
    """{option string: (action, effective default)} of every option but --help."""
    p = parser_of(command)
    defaults = config_defaults(command)
    out = {}
    for a in p._actions:
        if not a.option_strings or a.dest == "help":
            continue
        value = a.default
        if value is None and a.dest in defaults:
            value = defaults[a.dest]
        if value is None:
            m = re.search(r"\(default ([^\s():;,]+)\)", a.help or "")
            value = m.group(1) if m else None
        for s in a.option_strings:
            out[s] = (a, value)
    return out


# ----------------------------------------------------------------- the tables


def _cells(line: str) -> list:
    cells = re.split(r"(?<!\\)\|", line.strip().strip("|"))
    return [c.strip().replace("\\|", "|") for c in cells]


def doc_tables() -> dict:
    """{command: {option: (choices or None, default text or None, meaning)}} from cli.md."""
    text = CLI_MD.read_text()
    tables = {}
    for block in re.split(r"^## ", text, flags=re.M)[1:]:
        m = re.match(r"`python -m mjx_gait\.(\w+)`", block)
        if not m:
            continue
        rows, header = {}, None
        for line in block.splitlines():
            if not line.startswith("|"):
                header = None if not rows else header
                continue
            cells = _cells(line)
            if cells[0] == "option":
                header = cells
                continue
            if header is None or set(cells[0]) <= set("-: "):
                continue
            row = dict(zip(header, cells, strict=True))
            first = row["option"].replace("`", "")
            opts = re.findall(r"--[a-z][a-z0-9-]*", first)
            assert opts, f"docs/cli.md {m.group(1)}: a table row names no option: {line}"
            default = row.get("default")
            values = [None] * len(opts)
            if default is not None:
                head = default.replace("`", "").split(" (")[0].strip()
                parts = [v.strip() for v in head.split(", ")] if len(opts) > 1 else [head]
                values = parts if len(parts) == len(opts) else [head] * len(opts)
            for i, o in enumerate(opts):
                choice = re.search(re.escape(o) + r" ([\w-]+(?:\|[\w-]+)+)", first)
                choices = choice.group(1).split("|") if choice else None
                rows[o] = (choices, values[i], row.get("meaning", ""))
        tables[m.group(1)] = rows
    for cmd, parent in INHERITS.items():
        if cmd in tables and parent in tables:
            tables[cmd] = {**tables[parent], **tables[cmd]}
    return tables


def _same(doc: str, value) -> bool:
    if isinstance(value, bool):
        return False  # a flag's default is shown as an empty cell
    if isinstance(value, (list, tuple)):
        parts = [p.strip() for p in doc.split(",")]
        return len(parts) == len(value) and all(
            _same(p, v) for p, v in zip(parts, value, strict=True)
        )
    if isinstance(value, (int, float)):
        try:
            return float(doc) == float(value)
        except ValueError:
            return False
    return doc == str(value)


def table_problems(command: str, tables: dict) -> list:
    """Every disagreement between the command's parser and its cli.md table."""
    documented = tables.get(command)
    if documented is None:
        return [f"docs/cli.md has no option table under '## `python -m mjx_gait.{command}`'"]
    actual = parser_options(command)
    problems = []
    for o in sorted(set(actual) - set(documented)):
        problems.append(f"{command}: {o} is an option but not in docs/cli.md's table")
    for o in sorted(set(documented) - set(actual)):
        problems.append(f"{command}: docs/cli.md documents {o}, which the parser lacks")
    for o in sorted(set(actual) & set(documented)):
        action, value = actual[o]
        choices, doc, meaning = documented[o]
        if action.choices is not None and choices != list(action.choices):
            problems.append(
                f"{command}: {o} takes {'|'.join(action.choices)}; docs/cli.md shows "
                f"{'|'.join(choices) if choices else 'no choices'}"
            )
        if doc is None:  # a table without a default column: only "required" is checked
            if action.required and not meaning.startswith("required"):
                problems.append(f"{command}: {o} is required; docs/cli.md does not say so")
            continue
        if action.required:
            ok = doc == "required"
        elif isinstance(value, bool) or action.nargs == 0:
            ok = doc == ""
        elif value is None:
            ok = not re.match(r"^-?\d", doc)  # no value: the cell says in words ("bundled")
        else:
            ok = _same(doc, value)
        if not ok:
            shown = "required" if action.required else value
            problems.append(f"{command}: {o} defaults to {shown!r}; docs/cli.md says {doc!r}")
    return problems


@pytest.mark.parametrize("command", COMMANDS)
def test_cli_md_tables_match_the_parsers(command):
    assert table_problems(command, doc_tables()) == []


def test_the_table_check_sees_a_wrong_default_a_missing_and_an_extra_option():
    """The check above can fail: a doc whose sa table has one default changed, one row
    dropped and one option invented gives one problem for each."""
    tables = doc_tables()
    sa = dict(tables["sa"])
    choices, _, meaning = sa["--seed"]
    sa["--seed"] = (choices, "7", meaning)
    del sa["--replicas"]
    sa["--no-such-option"] = (None, "", "")
    problems = table_problems("sa", {**tables, "sa": sa})
    assert len(problems) == 3, problems
    assert any("--seed defaults to 0" in p for p in problems)
    assert any("--replicas is an option" in p for p in problems)
    assert any("--no-such-option" in p for p in problems)


# ----------------------------------------------------------------- citations


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def _plain(heading: str) -> str:
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    return re.sub(r"[`*]", "", text).strip().rstrip("#").strip()


def headings(path: pathlib.Path) -> tuple:
    """(plain heading texts, anchors with GitHub's -1, -2 suffixes for repeats)."""
    names, anchors, seen, fence = [], set(), {}, False
    for line in path.read_text().splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        m = None if fence else re.match(r"^#{1,6}\s+(.*)$", line)
        if m:
            name = _plain(m.group(1))
            names.append(name)
            a = anchor(name)
            n = seen.get(a, 0)
            seen[a] = n + 1
            anchors.add(a if n == 0 else f"{a}-{n}")
        if not fence:
            anchors.update(re.findall(r'<a id="([\w-]+)"></a>', line))  # an explicit anchor
    return names, anchors


def sources() -> dict:
    """{path: text} of every file whose citations are checked; a notebook's text is its
    cells, and line breaks with a comment's '#' are folded into single spaces."""
    paths = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for folder in ("mjx_gait", "benchmarks", "tests"):
        paths += sorted((ROOT / folder).rglob("*.py"))
    paths = [p for p in paths if p != ROOT / "tests" / "test_docs.py"]  # its examples
    texts = {}
    for p in paths:
        texts[p] = p.read_text()
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        texts[nb] = "\n".join("".join(c["source"]) for c in cells)
    return {p: re.sub(r"\s*\n\s*(?:#+ )?\s*", " ", t) for p, t in texts.items()}


_LINK = re.compile(r"([\w./-]*\.md)(?:#([\w-]+))?\)")  # ](docs/x.md#a) and ](x.md)
_ANCHOR = re.compile(r"(?<![\w/.-])([\w./-]*\.md)#([\w-]+)")  # docs/x.md#a in plain text
_QUOTED = re.compile(r"(docs/[\w-]+\.md|README(?:\.md)?),?\s+\(?[“\"]([^\"”]+)[\"”]")
_SELF = re.compile(r"\]\(#([\w-]+)\)")


def _target(src: pathlib.Path, ref: str):
    name = "README.md" if ref == "README" else ref
    for base in (src.parent, ROOT):
        p = (base / name).resolve()
        if p.is_file():
            return p
    return None


def citation_problems() -> list:
    problems, cache = [], {}

    def sections(path):
        if path not in cache:
            cache[path] = headings(path)
        return cache[path]

    for src, text in sources().items():
        rel = src.relative_to(ROOT)
        cited = set()
        for m in _LINK.finditer(text):
            if "://" not in text[max(0, m.start() - 80) : m.start()].split("(")[-1]:
                cited.add((m.group(1), "#", m.group(2)))
        for m in _ANCHOR.finditer(text):
            cited.add((m.group(1), "#", m.group(2)))
        for m in _QUOTED.finditer(text):
            cited.add((m.group(1), '"', m.group(2)))
        if src.suffix == ".md":
            for m in _SELF.finditer(text):
                cited.add((str(rel.name), "#", m.group(1)))
        for ref, kind, section in sorted(cited, key=str):
            target = _target(src, ref)
            if target is None:
                problems.append(f"{rel}: cites {ref}, which does not exist")
                continue
            if section is None:
                continue
            names, anchors = sections(target)
            if kind == "#":
                ok = section in anchors
            else:
                q = " ".join(section.replace("`", "").split()).casefold()
                ok = any(
                    n.casefold() == q or (n.casefold().startswith(q) and not n[len(q)].isalnum())
                    for n in names
                )
            if not ok:
                shown = f"{ref}#{section}" if kind == "#" else f'{ref} "{section}"'
                problems.append(f"{rel}: cites {shown}, which has no such heading")
    return problems


def test_every_cited_doc_section_exists():
    assert citation_problems() == []


def test_anchor_follows_github():
    assert anchor("The default run: sampled, chance-constrained") == (
        "the-default-run-sampled-chance-constrained"
    )
    assert anchor("`python -m mjx_gait.sa`") == "python--m-mjx_gaitsa"
    assert anchor(_plain("FOSM (Eqs. 35–36)")) == "fosm-eqs-3536"


def test_the_citation_check_sees_a_missing_heading(tmp_path, monkeypatch):
    """A file citing a heading that is not there is reported (the check can fail)."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.md").write_text("# A\n\n## Here\n\nSee [b](a.md#gone).\n")
    (tmp_path / "README.md").write_text('# R\n\nSee docs/a.md "Here" and README "Nowhere".\n')
    for folder in ("mjx_gait", "benchmarks", "tests", "notebooks"):
        (tmp_path / folder).mkdir()
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    problems = citation_problems()
    assert problems == [
        'README.md: cites README "Nowhere", which has no such heading',
        "docs/a.md: cites a.md#gone, which has no such heading",
    ], problems
