#!/usr/bin/env python3
"""manpages.config: lidar-focusd.toml(5) as scripts/config-manpage.py writes it from the real
config/README.md and config/default.toml.

Checks that the page formats without a groff warning; that every TOML table the shipped
configurations use is documented in its SCHEMA section and every key they set is named in
its table's entry there; that the EXAMPLE section, formatted, gives back default.toml line
for line, as typed (so that it can be copied); and that the generator refuses a README whose
Schema table is missing or malformed. Exit 77 (skipped) when no formatter is installed.

usage: config_manpage_test.py PROJECT_SOURCE_DIR
"""
import sys

try:
    import glob
    import os
    import re
    import shutil
    import subprocess
    import tempfile
except ImportError as e:  # a stripped-down python3
    print(f"skipped: python3 lacks a standard module: {e}")
    sys.exit(77)

SKIP = 77
failures = []


def fail(what):
    if what in failures:  # the same key of several tables of an array
        return
    failures.append(what)
    print(f"FAIL: {what}")


def generate(src, readme, default, output):
    return subprocess.run(
        [sys.executable, os.path.join(src, "scripts", "config-manpage.py"), "--readme", readme,
         "--default", default, "--version", "0.0.0-test", "--date", "2000-01-01",
         "--output", output],
        capture_output=True, text=True, timeout=30)


# --- troff source, the generator's subset ------------------------------------------------------

# \e last, so that the backslash it gives is not read as the start of another escape.
ESCAPES = [("\\%", ""), ("\\&", ""), ("\\-", "-"), ("\\(aq", "'"), ("\\(ga", "`"),
           ("\\(ti", "~"), ("\\(ha", "^"), ("\\(bu", "*"), ("\\ ", " "), ("\\e", "\\")]


def plain(troff_text):
    troff_text = re.sub(r"\\f[BIRP]", "", troff_text)
    for escape, text in ESCAPES:
        troff_text = troff_text.replace(escape, text)
    return troff_text


def schema_entries(page_lines):
    """{table name: the entry's text} from the .TP entries of the SCHEMA section."""
    starts = [i for i, l in enumerate(page_lines) if re.fullmatch(r'\.SH "?SCHEMA"?', l)]
    if not starts:
        return None
    start = starts[0]
    entries = {}
    i = start + 1
    while i < len(page_lines) and not page_lines[i].startswith(".SH"):
        if page_lines[i] == ".TP" and i + 1 < len(page_lines):
            tag = plain(page_lines[i + 1]).strip()
            body = []
            i += 2
            while i < len(page_lines) and not page_lines[i].startswith("."):
                body.append(plain(page_lines[i]))
                i += 1
            entries[tag.strip("[]")] = " ".join(body)
        else:
            i += 1
    return entries


# --- TOML files: table headers and keys --------------------------------------------------------

HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.-]+)\s*(\]\]?)\s*(#.*)?$")
KEY = re.compile(r"^\s*([A-Za-z0-9_-]+)\s*=")


def toml_tables(path):
    """[(header as written, table name, {keys})] of a file, in order; the keys before the
    first header under the name ''. Arrays of tables are one name (stage.axis)."""
    tables = [("", "", set())]
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.lstrip().startswith("#"):
                continue
            m = HEADER.match(line)
            if m:
                tables.append((m.group(1) + m.group(2) + m.group(3), m.group(2), set()))
                continue
            m = KEY.match(line)
            if m:
                tables[-1][2].add(m.group(1))
    return tables


def entry_for(name, entries):
    """The entry documenting table name: its own, or, for a table that the README documents
    inside its parent's entry ([[digitizer.licel.channel]] in [digitizer.licel]), the
    nearest parent's entry that names it."""
    if name in entries:
        return entries[name]
    parts = name.split(".")
    for n in range(len(parts) - 1, 0, -1):
        parent = ".".join(parts[:n])
        if parent in entries and (f"[[{name}]]" in entries[parent]
                                  or f"[{name}]" in entries[parent]):
            return entries[parent]
    return None


def check_schema(src, page_lines):
    entries = schema_entries(page_lines)
    if not entries:
        fail("the page has no SCHEMA section with .TP entries")
        return
    files = [os.path.join(src, "config", "default.toml")] + \
        sorted(glob.glob(os.path.join(src, "config", "examples", "*.toml")))
    page_text = plain("\n".join(page_lines))
    for path in files:
        rel = os.path.relpath(path, src)
        for header, name, keys in toml_tables(path):
            if not name:
                for key in sorted(keys):
                    if not re.search(rf"\b{re.escape(key)}\b", page_text):
                        fail(f"{rel}: top-level key {key} is not named in the page")
                continue
            entry = entry_for(name, entries)
            if entry is None:
                fail(f"{rel}: table {header} is not documented in the page's SCHEMA section")
                continue
            for key in sorted(keys):
                if not re.search(rf"(?<![\w.]){re.escape(key)}(?!\w)", entry):
                    fail(f"{rel}: key {key} of {header} is not named in its SCHEMA entry")


# --- Formatting -------------------------------------------------------------------------------------

def formatters():
    return shutil.which("groff"), shutil.which("man")


def check_warnings(page, groff, man):
    runs = []
    if groff:
        runs.append([groff, "-man", "-ww", "-z", page])
    if man:
        runs.append([man, "--warnings", "-E", "UTF-8", "-l", "-Tutf8", page])
    for cmd in runs:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=30,
                           env=dict(os.environ, MANWIDTH="80", LC_ALL="C.UTF-8"))
        if r.returncode != 0 or r.stderr.strip():
            fail(f"{' '.join(cmd[:-1])}: exit {r.returncode}, warnings:\n{r.stderr.strip()}")


def render(page, groff, man):
    """The page as text, without bold or underline."""
    env = dict(os.environ, MANWIDTH="80", LC_ALL="C.UTF-8", MAN_KEEP_FORMATTING="")
    if groff:
        cmd = [groff, "-man", "-Tutf8", "-P-cbou", page]
    else:
        cmd = [man, "-E", "UTF-8", "-l", "-P", "cat", page]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=30, env=env)
    if r.returncode != 0:
        fail(f"{' '.join(cmd)}: exit {r.returncode}: {r.stderr.strip()}")
        return ""
    # man's pager-less output may still overstrike; so may a groff without -P-cbou support.
    return re.sub(r".\x08", "", r.stdout)


def check_example(text, default_path):
    lines = text.splitlines()
    try:
        start = lines.index("EXAMPLE")
    except ValueError:
        fail("the formatted page has no EXAMPLE section")
        return
    section = []
    for line in lines[start + 1:]:
        if line and not line[0].isspace():
            break
        section.append(line.rstrip())
    indent = min(len(l) - len(l.lstrip()) for l in section if l.strip())
    # A groff without Debian's ASCII mapping renders \- as U+2212 and - as U+2010; either is
    # the generator's choice of glyph for "-", not a change to the text.
    body = [l[indent:].replace("\u2212", "-").replace("\u2010", "-") for l in section]
    with open(default_path, encoding="utf-8") as f:
        wanted = [l.rstrip() for l in f.read().expandtabs(8).splitlines() if l.strip()]
    at = 0
    for n, line in enumerate(wanted, 1):
        try:
            at = body.index(line, at) + 1
        except ValueError:
            near = [b for b in body if b.strip() and b.split()[0:1] == line.split()[0:1]][:1]
            fail(f"EXAMPLE: default.toml's line {line!r} is not in the formatted page (in "
                 f"order){'; nearest: ' + repr(near[0]) if near else ''}")
            return


# --- The generator's refusals ------------------------------------------------------------------

def check_refusals(src, work, readme_text):
    default = os.path.join(src, "config", "default.toml")
    schema_at = readme_text.index("## Schema")
    next_at = readme_text.find("\n## ", schema_at + 1)
    no_section = readme_text[:schema_at] + (readme_text[next_at + 1:] if next_at > 0 else "")
    no_table = "\n".join(l for l in readme_text.splitlines() if not l.startswith("|")) + "\n"
    bad_row = readme_text.replace("| `[fiber]` |", "| `[fiber]` | extra |", 1)
    bad_header = readme_text.replace("| `[fiber]` |", "| fiber |", 1)
    cases = [("without a Schema section", no_section, "Schema"),
             ("with a Schema section but no table", no_table, "Schema"),
             ("with a three-cell Schema row", bad_row, ":"),
             ("with a row whose section is not `[table]`", bad_header, "fiber")]
    if bad_row == readme_text or bad_header == readme_text:
        fail("the README has no `[fiber]` row to break for the malformed-row cases")
        return
    for what, text, mention in cases:
        readme = os.path.join(work, "README.md")
        output = os.path.join(work, "refused.5")
        with open(readme, "w", encoding="utf-8") as f:
            f.write(text)
        r = generate(src, readme, default, output)
        if r.returncode == 0:
            fail(f"the generator accepted a README {what}")
        elif mention not in r.stderr or "Traceback" in r.stderr:
            fail(f"the generator's message for a README {what} is not a clear one: "
                 f"{r.stderr.strip()!r}")
        if os.path.exists(output):
            fail(f"the generator left an output file for a README {what}")


def main(argv):
    if len(argv) != 2:
        print(__doc__)
        return 2
    src = os.path.abspath(argv[1])
    groff, man = formatters()
    if not groff and not man:
        print("skipped: neither groff nor man is installed (Debian: groff-base, man-db)")
        return SKIP
    readme = os.path.join(src, "config", "README.md")
    default = os.path.join(src, "config", "default.toml")
    with tempfile.TemporaryDirectory(prefix="config-manpage-") as work:
        page = os.path.join(work, "lidar-focusd.toml.5")
        r = generate(src, readme, default, page)
        if r.returncode != 0:
            fail(f"the generator failed on the real README: {r.stderr.strip()}")
            return 1
        again = os.path.join(work, "again.5")
        generate(src, readme, default, again)
        with open(page, encoding="utf-8") as f:
            page_text = f.read()
        with open(again, encoding="utf-8") as f:
            if f.read() != page_text:
                fail("two runs of the generator gave different pages")
        page_lines = page_text.splitlines()
        if not any(l.startswith('.TH LIDAR-FOCUSD.TOML 5 2000-01-01 "lidar-focus 0.0.0-test"')
                   for l in page_lines):
            fail("the page's .TH line does not carry the given date and version")
        if "@LIDAR_CONFIG_FILE@" not in page_text:
            fail("the page lacks the @LIDAR_CONFIG_FILE@ placeholder the install step fills")
        # The install step (cmake/install_paths.cmake) fails on a placeholder it does not know.
        unknown = set(re.findall(r"@LIDAR_[A-Z_]+@", page_text)) - {"@LIDAR_CONFIG_FILE@",
                                                                   "@LIDAR_DOCDIR@"}
        if unknown:
            fail(f"the page has placeholders the install step does not replace: {sorted(unknown)}")
        check_warnings(page, groff, man)
        check_schema(src, page_lines)
        check_example(render(page, groff, man), default)
        with open(readme, encoding="utf-8") as f:
            check_refusals(src, work, f.read())
    if failures:
        print(f"{len(failures)} failure(s)")
        return 1
    print("ok: lidar-focusd.toml(5) formats cleanly, documents every table and key, "
          "and reproduces default.toml")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
