#!/usr/bin/env python3
"""Writes lidar-focusd.toml(5) from config/README.md and config/default.toml.

The README is the configuration reference and default.toml the embedded default, so the page
is made from them rather than written by hand, so that it cannot drift from them. Only the
Markdown the README uses is understood (headings, paragraphs, numbered and bulleted lists,
inline code, links, emphasis and the Schema pipe table); anything the Schema table needs that
is missing or malformed is an error, so that a change to the README cannot quietly drop a
section from the page.

The configuration file's path is written as the placeholder @LIDAR_CONFIG_FILE@, which the
install step replaces, so that the page names the path the build actually uses.

usage: config-manpage.py --readme config/README.md --default config/default.toml
                         --version VERSION --date YYYY-MM-DD --output lidar-focusd.toml.5
"""
import argparse
import datetime
import os
import re
import sys

CONFIG_FILE = "@LIDAR_CONFIG_FILE@"
# Replaced at install time like CONFIG_FILE; docs/*.md are installed there under their own
# names, and config/README.md as CONFIGURATION.md.
DOC_DIR = "@LIDAR_DOCDIR@"
WRAP = 78


class ReadmeError(Exception):
    pass


# --- Inline Markdown to troff -------------------------------------------------------------------

def escape_char(c, literal):
    """One character of text as troff. In literal text (code, the example) every character
    must come out as typed, so that it can be copied: ASCII quotes and minus rather than the
    typographic glyphs groff may choose."""
    if c == "\\":
        return "\\e"
    if c == "-":
        return "\\-"
    if literal:
        return {"'": "\\(aq", "`": "\\(ga", "~": "\\(ti", "^": "\\(ha"}.get(c, c)
    return c


def escape_literal(text):
    return "".join(escape_char(c, True) for c in text)


def escape_prose(text):
    """Hyphens inside words stay hyphens; one that starts a word (an option, a negative
    number) or stands alone is a minus sign."""
    out = []
    for i, c in enumerate(text):
        if c == "-":
            before = text[i - 1] if i > 0 else " "
            out.append("-" if before.isalnum() else "\\-")
        else:
            out.append(escape_char(c, False))
    return "".join(out)


def looks_like_path(code):
    """File names are set in italics, as man pages do; everything else in code is bold."""
    if " " in code or code.startswith(("-", "'", '"', "scheme:")):
        return False
    return "/" in code or code.endswith((".toml", ".md", ".hpp", ".cpp"))


def code_span(code):
    # A short span stays on one output line ("\\ " does not break). A long one may break at
    # its spaces rather than leave a wide gap in the line before it, but an option stays
    # with its value.
    words = code.split(" ")
    text = escape_literal(words[0])
    for word in words[1:]:
        keep = len(code) <= 24 or not word.startswith("-")
        text += ("\\ " if keep else " ") + escape_literal(word)
    font = "I" if looks_like_path(code) else "B"
    return "\\f" + font + text + "\\fR"


INLINE = re.compile(
    r"(?P<code>`+)(?P<codetext>.+?)(?P=code)"
    r"|\[(?P<linktext>[^\]]+)\]\((?P<target>[^)\s]+)\)"
    r"|\*\*(?P<strong>[^*]+)\*\*"
    r"|\*(?P<em>[^*\s][^*]*)\*"
    r"|(?<![\w\\])_(?P<uem>[^_\s][^_]*)_(?!\w)")


def inline(text):
    """A paragraph's Markdown as troff text (one logical line, words separated by spaces)."""
    text = re.sub(r"\s+", " ", text.strip())
    out = []
    pos = 0
    for m in INLINE.finditer(text):
        out.append(prose(text[pos:m.start()]))
        if m.group("code"):
            out.append(code_span(m.group("codetext").strip()))
        elif m.group("linktext"):
            # Only the text: the target is a path in the repository, meaningless once installed.
            out.append(inline(m.group("linktext")))
        elif m.group("strong"):
            out.append("\\fB" + prose(m.group("strong")) + "\\fR")
        else:
            out.append("\\fI" + prose(m.group("em") or m.group("uem")) + "\\fR")
        pos = m.end()
    out.append(prose(text[pos:]))
    return "".join(out)


DOC_REFERENCE = re.compile(r"(?<![\w/])docs/([A-Z][A-Z0-9_]*\.md)\b")


def prose(text):
    # Markdown's backslash escapes (\| in a table cell) stand for the character itself.
    text = escape_prose(re.sub(r"\\([\\`*_{}\[\]()#+\-.!|])", r"\1", text))
    # A document of the source tree is named where the installed page's reader finds it.
    return DOC_REFERENCE.sub(lambda m: f"\\fI{DOC_DIR}/{m.group(1)}\\fR", text)


NO_HYPHENATION = re.compile(r"[/_=]|::|\w\.\w|\\f[BI]|\\-")


def unhyphenated(word):
    """Identifiers, file names and code are not to be hyphenated: \\% does that, but only at
    the start of an input word (elsewhere it marks a hyphenation point)."""
    return "\\%" + word if NO_HYPHENATION.search(word) else word


def fill(text):
    """troff text lines of at most WRAP columns where possible. A line may not start with
    . or ' (a request), and does not end after a word ending in . ! or ? unless a sentence
    ends there, because groff puts a sentence space after such a line end."""
    # A backslash-space is a space inside code, not a place to end the line.
    words = [unhyphenated(w) for w in re.split(r"(?<!\\) ", text) if w]
    lines, line = [], []
    width = 0

    def can_end_after(word):
        return not re.search(r"[.!?][)\]\"'*]*(\\f[RBIP])?$", word)

    for word in words:
        if line and width + 1 + len(word) > WRAP and can_end_after(line[-1]):
            lines.append(" ".join(line))
            line, width = [], 0
        line.append(word)
        width += len(word) + (1 if width else 0)
    if line:
        lines.append(" ".join(line))
    return [protect(l) for l in lines]


def protect(line):
    return "\\&" + line if line.startswith((".", "'")) else line


# --- Block Markdown -------------------------------------------------------------------------------

class Block:
    def __init__(self, kind, lineno, text="", marker="", rows=None):
        self.kind, self.lineno, self.text, self.marker, self.rows = kind, lineno, text, marker, rows


LIST_ITEM = re.compile(r"^(?P<indent> *)(?P<marker>[-*+]|\d+[.)])\s+(?P<text>.*)$")
HEADING = re.compile(r"^(?P<level>#{1,6})\s+(?P<text>.*?)\s*#*\s*$")


def blocks(lines):
    """Headings, paragraphs, list items and tables, with the line they start on."""
    out = []
    i = 0
    while i < len(lines):
        line = lines[i].rstrip("\n")
        n = i + 1
        if not line.strip():
            i += 1
            continue
        m = HEADING.match(line)
        if m:
            out.append(Block("heading", n, m.group("text"), str(len(m.group("level")))))
            i += 1
            continue
        if line.lstrip().startswith("|"):
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append((i + 1, lines[i].rstrip("\n")))
                i += 1
            out.append(Block("table", n, rows=rows))
            continue
        m = LIST_ITEM.match(line)
        if m:
            text = [m.group("text")]
            i += 1
            # Continuation lines are indented; a new item or a blank line ends the item.
            while i < len(lines) and lines[i].strip() and lines[i][:1] == " " \
                    and not LIST_ITEM.match(lines[i]):
                text.append(lines[i].strip())
                i += 1
            marker = m.group("marker")
            out.append(Block("item", n, " ".join(text), marker))
            continue
        text = [line.strip()]
        i += 1
        while i < len(lines) and lines[i].strip() and not HEADING.match(lines[i]) \
                and not LIST_ITEM.match(lines[i]) and not lines[i].lstrip().startswith("|"):
            text.append(lines[i].strip())
            i += 1
        out.append(Block("paragraph", n, " ".join(text)))
    return out


def split_row(line):
    """The cells of a pipe-table row; \\| is a literal bar, not a cell boundary."""
    body = line.strip()
    if body.startswith("|"):
        body = body[1:]
    if body.endswith("|") and not body.endswith("\\|"):
        body = body[:-1]
    return [c.strip() for c in re.split(r"(?<!\\)\|", body)]


SECTION_CELL = re.compile(r"^`(\[\[?[a-z0-9_-]+(\.[a-z0-9_-]+)*\]\]?)`$")


def schema_entries(readme, table):
    """(section header, keys text) for each row of the Schema table."""
    rows = table.rows
    if len(rows) < 3:
        raise ReadmeError(f"{readme}:{table.lineno}: the Schema table needs a header row, "
                          "a delimiter row and at least one section")
    header = split_row(rows[0][1])
    if len(header) != 2:
        raise ReadmeError(f"{readme}:{rows[0][0]}: the Schema table's header has {len(header)} "
                          "columns, expected 2 (Section | Keys)")
    if not all(re.fullmatch(r":?-{3,}:?", c) for c in split_row(rows[1][1])):
        raise ReadmeError(f"{readme}:{rows[1][0]}: the Schema table's second row is not a "
                          "delimiter row (|---|---|)")
    entries = []
    seen = set()
    for n, line in rows[2:]:
        cells = split_row(line)
        if len(cells) != 2:
            raise ReadmeError(f"{readme}:{n}: Schema row has {len(cells)} cells, expected 2 "
                              f"(`[section]` | keys): {line.strip()[:60]}")
        m = SECTION_CELL.match(cells[0])
        if not m:
            raise ReadmeError(f"{readme}:{n}: Schema row's first cell {cells[0]!r} is not a "
                              "TOML table header in backticks, e.g. `[receiver]` or "
                              "`[[stage.axis]]`")
        if not cells[1]:
            raise ReadmeError(f"{readme}:{n}: Schema row {m.group(1)} has no keys")
        if m.group(1) in seen:
            raise ReadmeError(f"{readme}:{n}: Schema row {m.group(1)} appears twice")
        seen.add(m.group(1))
        entries.append((m.group(1), cells[1]))
    return entries


# --- The page ---------------------------------------------------------------------------------------

def macro_argument(text):
    """A heading as one quoted macro argument: troff has no escape for " inside one."""
    return '"' + escape_prose(text.replace('"', "'")) + '"'


def section_title(text):
    title = macro_argument(text.upper())
    return f".SH {title}"


def render_blocks(readme, blks, out, title=None):
    """Blocks of one man section. Returns the Schema entries found (if any)."""
    schema = None
    # .PP only between blocks: right after .SH it is redundant, and .IP/.TP start their own.
    need_pp = False
    for b in blks:
        if b.kind == "heading":
            out.append(f".SS {macro_argument(b.text)}")
            need_pp = False
        elif b.kind == "table":
            if title != "Schema":
                raise ReadmeError(f"{readme}:{b.lineno}: a table outside the \"## Schema\" "
                                  "section (only the Schema table has a man page form)")
            if schema is not None:
                raise ReadmeError(f"{readme}:{b.lineno}: a second table in the Schema section")
            schema = schema_entries(readme, b)
            for name, keys in schema:
                out.append(".TP")
                out.append("\\fB" + escape_literal(name) + "\\fR")
                out.extend(fill(inline(keys)))
            need_pp = True
        elif b.kind == "item":
            if b.marker[0].isdigit():
                out.append(f".IP {b.marker[:-1]}. 4")
            else:
                out.append(".IP \\(bu 2")
            out.extend(fill(inline(b.text)))
            need_pp = True
        else:
            if need_pp:
                out.append(".PP")
            out.extend(fill(inline(b.text)))
            need_pp = True
    return schema


def split_sections(readme, blks):
    """The intro (everything before the first ## heading, less the # title) and the
    README's ## sections as (title, blocks)."""
    intro, sections = [], []
    current = intro
    for b in blks:
        if b.kind == "heading" and b.marker == "1":
            if intro or sections:
                raise ReadmeError(f"{readme}:{b.lineno}: a second top-level (#) heading")
            continue
        if b.kind == "heading" and b.marker == "2":
            current = []
            sections.append((b.text, b.lineno, current))
            continue
        current.append(b)
    return intro, sections


def example_lines(default_text):
    out = [".nf"]
    for line in default_text.expandtabs(8).splitlines():
        out.append(protect(escape_literal(line.rstrip())))
    out.append(".fi")
    return out


def page(readme, readme_text, default_text, version, date):
    blks = blocks(readme_text.splitlines())
    intro, sections = split_sections(readme, blks)
    if not intro:
        raise ReadmeError(f"{readme}: no introduction before the first ## heading")
    titles = [t for t, _, _ in sections]
    if "Schema" not in titles:
        raise ReadmeError(f"{readme}: no \"## Schema\" section (the table of the "
                          "configuration's sections)")
    out = [
        ".\\\" Generated by scripts/config-manpage.py from config/README.md and",
        ".\\\" config/default.toml; edit those, not this file.",
        f'.TH LIDAR-FOCUSD.TOML 5 {date} "lidar-focus {version}" "File Formats"',
        ".\\\" Left-adjusted: the text is dense with long identifiers that cannot be broken,",
        ".\\\" and full adjustment would spread the words around them.",
        ".ad l",
        ".SH NAME",
        "lidar\\-focusd.toml \\- configuration file of lidar\\-focusd",
        ".SH SYNOPSIS",
        f"\\fI{CONFIG_FILE}\\fR",
        ".SH DESCRIPTION",
        "\\fBlidar\\-focusd\\fR(8) reads its configuration from the TOML file given with",
        f"\\fB\\-\\-config\\fR; the service unit gives it \\%\\fI{CONFIG_FILE}\\fR.",
        "\\fBlidar\\-focusd \\-\\-check\\-config\\fR \\fIFILE\\fR checks a file without",
        "starting anything.",
        ".PP",
    ]
    render_blocks(readme, intro, out)
    for title, lineno, body in sections:
        out.append(section_title(title))
        schema = render_blocks(readme, body, out, title)
        if title == "Schema" and schema is None:
            raise ReadmeError(f"{readme}:{lineno}: the \"## Schema\" section has no table "
                              "(| Section | Keys | with one row per TOML table)")
    out.append(".SH EXAMPLE")
    out.extend(fill("The embedded default configuration, as \\fBlidar\\-focusd "
                    "\\-\\-print\\-default\\-config\\fR prints it and \\fBlidar\\-focusd "
                    "\\-\\-simulate\\fR uses it: every device simulated."))
    out.append(".PP")
    out.extend(example_lines(default_text))
    out.extend([
        ".SH FILES",
        ".TP",
        f"\\fI{CONFIG_FILE}\\fR",
        "The configuration file of the installed service.",
        ".SH NOTES",
    ])
    out.extend(fill(
        "This page is made from \\fIconfig/README.md\\fR of the lidar\\-focus source tree, "
        f"installed as \\fI{DOC_DIR}/CONFIGURATION.md\\fR. The other names of that tree "
        "it uses, such as \\fIconfig/default.toml\\fR (the configuration under EXAMPLE "
        "above), \\fIconfig/examples/\\fR and \\fIinclude/lidar/config/config.hpp\\fR, "
        "are files of the source, not of the installed package."))
    out.extend([
        ".SH SEE ALSO",
        "\\fBlidar\\-focusd\\fR(8), \\fBlidarctl\\fR(1), \\fBlidar\\-model\\fR(1)",
    ])
    return "\n".join(out) + "\n"


def main(argv):
    ap = argparse.ArgumentParser(description="Write lidar-focusd.toml(5) from the "
                                 "configuration reference and the default configuration.")
    ap.add_argument("--readme", required=True, help="config/README.md")
    ap.add_argument("--default", required=True, help="config/default.toml")
    ap.add_argument("--version", required=True, help="the version the page's footer names")
    ap.add_argument("--date", required=True, help="YYYY-MM-DD, the page's date")
    ap.add_argument("--output", required=True, help="the man page to write")
    args = ap.parse_args(argv)
    try:
        datetime.date.fromisoformat(args.date)
    except ValueError:
        sys.exit(f"config-manpage.py: --date {args.date!r} is not a date YYYY-MM-DD")
    if not re.fullmatch(r"[0-9A-Za-z.+~_-]+", args.version):
        sys.exit(f"config-manpage.py: --version {args.version!r} has characters a man "
                 "page footer cannot hold (letters, digits and .+~_- only)")
    try:
        with open(args.readme, encoding="utf-8") as f:
            readme_text = f.read()
        with open(args.default, encoding="utf-8") as f:
            default_text = f.read()
    except OSError as e:
        sys.exit(f"config-manpage.py: {e.filename}: {e.strerror}")
    try:
        text = page(args.readme, readme_text, default_text, args.version, args.date)
    except ReadmeError as e:
        sys.exit(f"config-manpage.py: {e}")
    # Written whole, then renamed, so that a failed run leaves no half page for make to
    # take as up to date.
    tmp = args.output + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.replace(tmp, args.output)


if __name__ == "__main__":
    main(sys.argv[1:])
