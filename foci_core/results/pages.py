"""Results pages: named sections of a Markdown page that a command writes again, with the command that made
them printed beside; and the options the benchmark scripts share to write one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError
from foci_core.files import write_text_atomic

SECTION_START = "<!-- foci:section {name} -->"


SECTION_END = "<!-- /foci:section {name} -->"


def write_section(document: Path, name: str, body: str) -> None:
    """Put `body` into `document` between the markers of section `name` (replacing what was
    there, or appended at the end), so a results page is regenerated, never typed."""

    start, end = SECTION_START.format(name=name), SECTION_END.format(name=name)
    text = read_results_page(document)
    block = f"{start}\n{body.rstrip()}\n{end}"
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + ("\n\n" if text.strip() else "") + block + "\n"
    write_text_atomic(document, text)


PAGE_SUFFIXES = (".md", ".markdown")


def read_results_page(document: Path) -> str:
    """The text of a results page ("" for one not written yet), refused in one line when
    `document` is something else: not Markdown, not text, or with section markers cut apart,
    so that writing a section never destroys another file (an ablation.json, say)."""

    document = Path(document)
    if document.suffix.lower() not in PAGE_SUFFIXES:
        raise DataFileError(
            f"--into {document}: not a results page (expected a Markdown file ending in "
            f"{' or '.join(PAGE_SUFFIXES)}, e.g. docs/RESULTS.md)"
        )
    if not document.exists():
        return ""
    if not document.is_file():
        raise DataFileError(f"--into {document}: a folder, not a results page (a Markdown file)")
    try:
        text = document.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataFileError(f"--into {document}: not a results page (not UTF-8 text: {exc.reason})") from None
    starts, ends = text.count("<!-- foci:section "), text.count("<!-- /foci:section ")
    if starts != ends:
        raise DataFileError(
            f"--into {document}: its section markers do not pair up ({starts} openings, {ends} "
            "closings); mend the page before a section is written into it"
        )
    return text


def write_script_section(document: Path, title: str, argv: list[str], body: str) -> None:
    """A benchmark script's output as section `title` of `document`, headed by the command line
    (`python <argv>`) that wrote it, so that it can be run again."""
    import shlex

    command = "python " + " ".join(shlex.quote(a) for a in argv)
    write_section(document, title, f"## {title}\n\nWritten by:\n\n```\n{command}\n```\n\n{body}\n")


def add_section_options(parser: Any, what: str = "the tables") -> None:
    """`--into PAGE --section TITLE` on a benchmark script's argparse parser: where it writes
    `what` as a section of the results page (`write_script_section`)."""
    parser.add_argument("--into", type=Path, help=f"write {what} into this results page (docs/results/<topic>.md) ...")
    parser.add_argument("--section", help="... as the section of this title (with the command that wrote it)")


def section_wanted(parser: Any, args: Any) -> bool:
    """Whether the parsed `args` ask for a results-page section; one given without the other is a
    usage error, reported by `parser` like any other."""
    if (args.into is None) != (args.section is None):
        parser.error("--into and --section go together")
    return args.into is not None
