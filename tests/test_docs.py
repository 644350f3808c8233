"""The docs match the command line (as sqlite-utils' test_docs does).

(a) every command has ``docs/commands/<name>.md``; (b) every visible long option of a
command appears in its page, and the page's Options table lists exactly those; (c) every
``terrainctl <command>`` in a shell example of README.md and docs/ names a real command and
only options it has (a recorded run may use a hidden deprecated alias, a synopsis shows
today's names) and, where the example is concrete (no synopsis brackets), parses as that
command would parse it; (d) every relative link in README.md and docs/ points at a file
(and, for ``page.md#anchor``, at a heading of it);
(e) inline mentions in the prose use today's names: `` `[terrainctl] <command> --opt` ``
anywhere, and a bare `` `--opt` `` on that command's page, name options ``--help`` shows;
every ``--model``, ``--extractor`` and ``--preset`` value is described in its page, and
docs/architecture.md's tree has a line for every module.

The commands and options come from the live Typer app, so renaming an option makes these
tests name the page and the line to update.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import pytest
import typer
import typer.main

from terrainctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
COMMAND_DOCS = DOCS / "commands"
PAGES = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
# fenced blocks whose lines are shell: every line a command (sh) or only prompted lines
SHELL = {"sh", "bash", "shell"}
PROMPTED = {"console", ""}
PROMPT = re.compile(r"^\s*(?:[\w.@~:/-]*\$)\s+(?P<cmd>.*)$")
FENCE = re.compile(r"^\s*```(?P<lang>[\w-]*)\s*$")
LINK = re.compile(r"(?<!!)\[[^\]]*\]\((?P<target>[^)\s]+)\)")
# synopsis notation: optional parts, alternatives, repetition
SYNOPSIS = re.compile(r"[\[\]()|]|\.\.\.|…")


def _commands() -> dict[str, Any]:
    return dict(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def _rel(path: Path) -> str:
    """A page as the messages name it: relative to the repository (else its name)."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else path.name


def visible_options(command: Any) -> list[str]:
    """Long option names a user sees in ``--help`` (hidden aliases and --help left out)."""
    names: list[str] = []
    for param in command.params:
        if param.param_type_name != "option" or getattr(param, "hidden", False):
            continue
        names += [o for o in (*param.opts, *param.secondary_opts) if o.startswith("--")]
    return [n for n in names if n != "--help"]


def all_options(command: Any) -> set[str]:
    """Every name the parser accepts, short, long and hidden, and --help."""
    names = {"--help"}
    for param in command.params:
        if param.param_type_name == "option":
            names |= {*param.opts, *param.secondary_opts}
    return names


def _short(command: Any) -> set[str]:
    """The visible one-letter names (``-o``)."""
    return {
        o
        for param in command.params
        if param.param_type_name == "option" and not getattr(param, "hidden", False)
        for o in param.opts
        if not o.startswith("--")
    }


def mentions(text: str, option: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", text) is not None


def options_table(text: str) -> list[str]:
    """The option names of the rows of the page's ``## Options`` table (first cell)."""
    section = re.split(r"(?m)^## Options$", text, maxsplit=1)
    if len(section) < 2:
        return []
    rows = []
    for line in section[1].split("\n## ", 1)[0].splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            rows += re.findall(r"`(--?[\w-]+)`", line.split("|")[1])
    return rows


# -- (c) shell examples -------------------------------------------------------------------


@dataclass(frozen=True)
class Example:
    page: str
    line: int
    text: str


def shell_lines(path: Path) -> list[Example]:
    """The shell command lines of the fenced sh/bash/console (and untagged) blocks.

    In console and untagged blocks only prompted lines (``$ ...``, ``head$ ...``) are
    commands; a line ending in a backslash, or an indented line starting with ``[``, ``(``
    or ``-`` right after a command, continues it (the synopsis layout of the pages).
    """
    found: list[Example] = []
    lang: str | None = None
    current: list[str] = []
    start = 0
    open_ = False  # the previous line was part of a command

    def flush() -> None:
        nonlocal current, open_
        if current:
            found.append(Example(_rel(path), start, " ".join(current)))
        current, open_ = [], False

    for number, line in enumerate(path.read_text().splitlines(), 1):
        fence = FENCE.match(line)
        if fence:
            flush()
            lang = fence["lang"].lower() if lang is None else None
            continue
        if lang is None or lang not in SHELL | PROMPTED:
            continue
        continues = open_ and (
            (current and current[-1].endswith("\\"))
            or (line[:1].isspace() and line.strip()[:1] in "[(-")
        )
        if continues:
            current[-1] = current[-1].removesuffix("\\").rstrip()
            current.append(line.strip())
            open_ = True
            continue
        flush()
        command = line.strip() if lang in SHELL else (m["cmd"] if (m := PROMPT.match(line)) else "")
        if command and not command.startswith("#"):
            current, start, open_ = [command], number, True
    flush()
    return [e for e in found if re.search(r"(?<![\w.-])terrainctl(?![\w.-])", e.text)]


def invocations(text: str) -> list[list[str]]:
    """The argument lists after each ``terrainctl`` of one shell line."""
    try:
        tokens = shlex.split(text.removesuffix("\\"), comments=True)
    except ValueError:
        tokens = text.split()
    found: list[list[str]] = []
    current: list[str] | None = None
    depth = 0
    for i, token in enumerate(tokens):
        if token == "terrainctl" or token.endswith("/terrainctl"):
            current = []
            found.append(current)
            depth = 0
            continue
        if current is None:
            continue
        # a synopsis alternative (`FEATURES... | PROBS.parquet`, `| --grid none`) goes on;
        # a pipe into another program, a redirect or a list operator ends the invocation
        after = tokens[i + 1] if i + 1 < len(tokens) else ""
        alternative = token == "|" and (depth > 0 or after[:1] in "-[(" or after[:1].isupper())
        ends = token in {"|", "||", "&&", ";", "&"} or token.startswith((">", "2>"))
        if ends and not alternative:
            current = None
            continue
        depth += token.count("[") + token.count("(") - token.count("]") - token.count(")")
        current.append(token)
    return found


def check_example(example: Example, commands: dict[str, Any]) -> list[str]:
    """What is wrong with one example: an unknown command, an option it lacks, a parse error."""
    problems = []
    for args in invocations(example.text):
        where = f"{example.page}:{example.line}"
        if not args or args[0] in {"--help", "--version"}:
            continue
        name = args[0].strip("[]()")
        if name not in commands:
            problems.append(f"{where}: `terrainctl {name}` is not a command ({example.text})")
            continue
        # a recorded run may use a deprecated (hidden) alias; a synopsis shows today's names
        synopsis = SYNOPSIS.search(" ".join(args[1:])) is not None
        command = commands[name]
        known = (
            {*visible_options(command), *_short(command), "--help"}
            if synopsis
            else all_options(command)
        )
        for token in args[1:]:
            option = token.lstrip("[(").rstrip("])….").split("=", 1)[0]
            if re.match(r"--?[A-Za-z]", option) and option not in known:
                what = "shows" if synopsis else "has"
                problems.append(
                    f"{where}: `terrainctl {name}` {what} no option {option} ({example.text})"
                )
        if not synopsis and not problems:
            problems += _parse(command, name, args[1:], where)
    return problems


def _parse(command: Any, name: str, args: list[str], where: str) -> list[str]:
    """The --help-level shape: the command's own parser accepts the arguments."""
    try:
        with command.make_context(name, list(args)):
            pass
    except Exception as err:  # click's UsageError / BadParameter, typer's vendored click
        if type(err).__name__ in {"Exit"}:
            return []
        return [f"{where}: `terrainctl {name} {' '.join(args)}` does not parse: {err}"]
    return []


def _all_examples() -> list[Example]:
    return [e for page in PAGES for e in shell_lines(page)]


# -- (d) links -----------------------------------------------------------------------------


def _prose(text: str) -> str:
    """The text outside fenced code blocks (those lines blanked, so line numbers hold)."""
    keep, inside = [], False
    for line in text.splitlines():
        fence = FENCE.match(line) is not None
        inside = inside != fence
        keep.append("" if inside or fence else line)
    return "\n".join(keep)


def _line(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces → hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    return {slug(m[1]) for m in re.finditer(r"(?m)^#+\s+(.*)$", _prose(path.read_text()))}


def broken_links(path: Path) -> list[str]:
    problems = []
    prose = _prose(path.read_text())
    for match in LINK.finditer(prose):
        target, where = match["target"], f"{_rel(path)}:{_line(prose, match.start())}"
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            problems.append(f"{where}: link {target} points at no file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            problems.append(f"{where}: link {target}: {dest.name} has no heading #{anchor}")
    return problems


# -- (e) inline mentions -------------------------------------------------------------------


def stale_mentions(path: Path, commands: dict[str, Any], own: str | None) -> list[str]:
    """Inline code spans of the prose that name an option no command shows any more.

    ``own``: the command whose page ``path`` is: its bare `` `--opt` `` spans are that
    command's options (another command's are written `` `train --opt` ``).
    """
    visible = {name: {*visible_options(c), "-o", "--help"} for name, c in commands.items()}
    problems = []
    prose = _prose(path.read_text())
    for match in re.finditer(r"`([^`]+)`", prose):
        span, where = match[1], f"{_rel(path)}:{_line(prose, match.start())}"
        words = span.split()
        words = words[1:] if words[:1] == ["terrainctl"] else words
        if words and words[0] in commands:
            options = [w.strip("[](),.…").split("=")[0] for w in words[1:]]
            bad = [o for o in options if re.match(r"--?[A-Za-z]", o) and o not in visible[words[0]]]
            problems += [f"{where}: `{span}`: {words[0]} shows no option {o}" for o in bad]
        elif own and words and re.match(r"--[A-Za-z]", words[0]):
            option = words[0].rstrip(",.").split("=")[0]
            if option not in visible[own]:
                problems.append(f"{where}: `{span}`: {own} shows no option {option}")
    return problems


# -- the tests ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_command_has_a_page(name: str) -> None:
    page = COMMAND_DOCS / f"{name}.md"
    assert page.is_file(), f"`terrainctl {name}` has no page: write docs/commands/{name}.md"
    readme = (ROOT / "README.md").read_text()
    assert f"(docs/commands/{name}.md)" in readme, f"README.md's command table lacks {name}"


def test_every_page_is_a_command() -> None:
    stale = sorted(p.stem for p in COMMAND_DOCS.glob("*.md"))
    assert [s for s in stale if s not in _commands()] == []


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_option_is_in_its_page(name: str) -> None:
    command = _commands()[name]
    text = (COMMAND_DOCS / f"{name}.md").read_text()
    missing = [o for o in visible_options(command) if not mentions(text, o)]
    assert not missing, (
        f"docs/commands/{name}.md does not mention {', '.join(missing)} "
        f"(options of `terrainctl {name}`): add a row to its Options table"
    )


@pytest.mark.parametrize("name", sorted(_commands()))
def test_the_options_table_lists_each_visible_option_once(name: str) -> None:
    command = _commands()[name]
    rows = [
        r for r in options_table((COMMAND_DOCS / f"{name}.md").read_text()) if r.startswith("--")
    ]
    visible = visible_options(command)
    extra = [r for r in rows if r not in visible]
    assert not extra, (
        f"docs/commands/{name}.md's Options table lists {', '.join(extra)}, which "
        f"`terrainctl {name} --help` does not show (renamed or removed): update those rows"
    )
    twice = sorted({r for r in rows if rows.count(r) > 1})
    assert not twice, f"docs/commands/{name}.md's Options table lists {twice} twice"
    assert sorted(rows) == sorted(visible), f"docs/commands/{name}.md's Options table lacks " + (
        ", ".join(o for o in visible if o not in rows)
    )


def test_every_model_extractor_and_preset_is_in_its_page() -> None:
    from terrainctl.core.models import MODELS
    from terrainctl.features.registry import EXTRACTORS
    from terrainctl.synthetic import PRESETS

    for page, option, names in [
        ("train", "--model", [*MODELS, "auto"]),
        ("features", "--extractor", list(EXTRACTORS)),
        ("synth-dataset", "--preset", list(PRESETS)),
    ]:
        text = (COMMAND_DOCS / f"{page}.md").read_text()
        missing = [n for n in names if f"`{n}`" not in text]
        assert not missing, f"docs/commands/{page}.md does not describe {option} {missing}"


def test_architecture_lists_every_module() -> None:
    text = (DOCS / "architecture.md").read_text()
    tree = text.split("## The tree", 1)[1].split("\n## ", 1)[0]
    package = ROOT / "src" / "terrainctl"
    missing = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package)
        folder = f"{rel.parent}/" if rel.parent != Path() else ""
        if not re.search(rf"(?m)^\s+{re.escape(path.name)}\s", tree) or (
            folder and not re.search(rf"(?m)^\s+{re.escape(rel.parent.name)}/", tree)
        ):
            missing.append(f"{folder}{path.name}")
    assert not missing, f"docs/architecture.md's tree lacks {missing}: add one line each"


def test_the_shell_examples_name_real_commands_and_options() -> None:
    commands = _commands()
    examples = _all_examples()
    assert len(examples) > 30  # the pages' synopses and real runs are all found
    problems = [p for e in examples for p in check_example(e, commands)]
    assert not problems, "\n".join(problems)


def test_inline_mentions_use_todays_option_names() -> None:
    commands = _commands()
    problems = [
        p
        for page in PAGES
        for p in stale_mentions(page, commands, page.stem if page.parent == COMMAND_DOCS else None)
    ]
    assert not problems, "\n".join(problems)


def test_every_relative_link_points_at_a_file() -> None:
    problems = [p for page in PAGES for p in broken_links(page)]
    assert not problems, "\n".join(problems)


# -- the checkers see what they must ---------------------------------------------------------


def test_the_example_checker_sees_a_wrong_option_and_command(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        "```console\n"
        "$ terrainctl ingest DATASET -o CAPTURES [--keep-going]\n"
        "                     [--no-such-flag] [--json]\n"
        "$ terrainctl energize caps\n"
        "ingest → caps\n"
        "```\n"
        "```\n"
        "$ terrainctl evaluate m.skops f.parquet --min-accuracy \\\n"
        "    lots\n"
        "$ COLUMNS=200 terrainctl fuse a.parquet b.parquet --rule all >/dev/null\n"
        "$ terrainctl evaluate M.skops F... | PROBS.parquet [--gone] | tail -n 3 --lines\n"
        "```\n"
        "```toml\n$ terrainctl not-a-shell-block --x\n```\n"
    )
    examples = shell_lines(page)
    assert [(e.line, invocations(e.text)[0][0]) for e in examples] == [
        (2, "ingest"),
        (4, "energize"),
        (8, "evaluate"),
        (10, "fuse"),
        (11, "evaluate"),
    ]
    problems = [p for e in examples for p in check_example(e, _commands())]
    assert len(problems) == 4, problems
    assert "page.md:2: `terrainctl ingest` shows no option --no-such-flag" in problems[0]
    assert "page.md:4: `terrainctl energize` is not a command" in problems[1]
    assert "page.md:8: `terrainctl evaluate m.skops f.parquet --min-accuracy lots`" in problems[2]
    assert "does not parse" in problems[2]
    assert "page.md:11: `terrainctl evaluate` shows no option --gone" in problems[3]


def test_a_synopsis_shows_todays_names_a_recorded_run_may_use_an_alias() -> None:
    demo = typer.Typer()

    @demo.command()
    def run(
        new: Annotated[int, typer.Option("-n", "--new")] = 0,
        old: Annotated[int, typer.Option("--old", hidden=True)] = 0,
    ) -> None: ...

    @demo.command()
    def other() -> None: ...

    commands = dict(typer.main.get_command(demo).commands)  # type: ignore[attr-defined]
    assert visible_options(commands["run"]) == ["--new"]
    assert check_example(Example("p.md", 1, "terrainctl run --old 3 -n 1"), commands) == []
    assert check_example(Example("p.md", 2, "terrainctl run [--new N] [-n N]"), commands) == []
    (problem,) = check_example(Example("p.md", 3, "terrainctl run [--old N]"), commands)
    assert problem.startswith("p.md:3: `terrainctl run` shows no option --old")


def test_the_option_checks_see_a_missing_and_a_stale_row() -> None:
    table = (
        "## Options\n\n| option | what |\n|---|---|\n| `-o`, `--output` | x |\n| `--old` | y |\n"
    )
    assert options_table(table + "\n## Next\n| `--not-a-row` | z |\n") == [
        "-o",
        "--output",
        "--old",
    ]
    assert mentions("use `--cycles 3`", "--cycles")
    assert not mentions("use `--cycles-per-run 3`", "--cycles")
    assert "--cycles-per-run" in visible_options(_commands()["synth-dataset"])


def test_the_mention_checker_sees_a_stale_name(tmp_path: Path) -> None:
    page = tmp_path / "fuse.md"
    page.write_text(
        "Use `--rule all`, `train --oof-probs X`, `terrainctl evaluate --probs-gone P`\n"
        "and `--no-such`; `make demo --x` is not ours.\n```\n`--in-code`\n```\n"
    )
    assert stale_mentions(page, _commands(), "fuse") == [
        "fuse.md:1: `terrainctl evaluate --probs-gone P`: evaluate shows no option --probs-gone",
        "fuse.md:2: `--no-such`: fuse shows no option --no-such",
    ]


def test_the_link_checker_sees_a_missing_file_and_anchor(tmp_path: Path) -> None:
    (tmp_path / "b.md").write_text("# Topics → modalities, `terrainctl.toml`\n")
    page = tmp_path / "a.md"
    page.write_text(
        "[ok](b.md#topics--modalities-terrainctltoml) [web](https://example.org/x)\n"
        "[gone](c.md) [no anchor](b.md#nope)\n```\n[in code](d.md)\n```\n"
    )
    assert broken_links(page) == [
        "a.md:2: link c.md points at no file",
        "a.md:2: link b.md#nope: b.md has no heading #nope",
    ]
