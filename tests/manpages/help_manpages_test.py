#!/usr/bin/env python3
"""manpages.help: the man pages help2man made from the programs' --help (man/CMakeLists.txt)
carry what the help says, laid out as a man page. help2man reads the help by its layout
("Usage:", "Options:", two spaces between an option and its text); a help text that drifts
from that layout still yields a page, only a wrong one, so this checks, for each program:

  1. the page formats without warnings (groff -man -ww);
  2. it has NAME (with the text of man/PROGRAM.h2m), SYNOPSIS and DESCRIPTION sections,
     and OPTIONS where the help has an "Options:" heading;
  3. every option the help lists ("  --name") is an entry of the page (a .TP tag), and
     every command of lidarctl and lidar-model is on the page;
  4. the page's version is the program's (--version).

Usage: help_manpages_test.py SOURCE_DIR MAN_DIR BIN_DIR
Exit 0, 1 on a failure, 77 (skipped) when groff is missing or the tree has no man pages.
"""
import re
import shutil
import subprocess
import sys
from pathlib import Path

PAGES = {
    "lidar-focusd": "8",
    "lidarctl": "1",
    "lidar-model": "1",
    "lidar-sim-stage": "1",
    "lidar-sim-licel": "1",
}


def run(*args):
    return subprocess.run(args, capture_output=True, text=True, check=False)


def render(page):
    """The page as text, without hyphenation, one paragraph per line where it fits."""
    out = run("groff", "-man", "-Tutf8", "-rLL=200n", "-P-cbou", "-ww", "-rHY=0", str(page))
    text = out.stdout.replace("\u2010", "-").replace("\u2212", "-")
    return out, text


def main():
    if len(sys.argv) != 4:
        print(__doc__.splitlines()[-2], file=sys.stderr)
        return 2
    source, man_dir, bin_dir = (Path(a) for a in sys.argv[1:])
    if shutil.which("groff") is None:
        print("manpages.help: SKIP: groff is not installed (Debian package groff-base)")
        return 77
    if not (man_dir / "lidarctl.1").exists():
        print(f"manpages.help: SKIP: no man pages in {man_dir} (LIDAR_BUILD_MANPAGES=OFF)")
        return 77
    failures = []

    def fail(what):
        failures.append(what)
        print(f"manpages.help: FAIL: {what}")

    for program, section in PAGES.items():
        page = man_dir / f"{program}.{section}"
        help_text = run(str(bin_dir / program), "--help").stdout
        source_page = page.read_text(encoding="utf-8")
        out, text = render(page)
        if out.returncode != 0 or out.stderr.strip():
            fail(f"{page.name}: groff: {out.stderr.strip() or out.returncode}")
        headings = re.findall(r"^\.SH \"?([A-Z ]+)\"?$", source_page, re.M)
        for heading in ("NAME", "SYNOPSIS", "DESCRIPTION"):
            if heading not in headings:
                fail(f"{page.name}: no {heading} section (is the help's first line 'Usage: ...'?)")
        if re.search(r"^Options:$", help_text, re.M) and "OPTIONS" not in headings:
            fail(f"{page.name}: the help has 'Options:' but the page no OPTIONS section")
        name_line = (source / "man" / f"{program}.h2m").read_text(encoding="utf-8")
        summary = re.search(r"^\[NAME\]\n\S+ \\- (.+)$", name_line, re.M)
        if summary is None or summary.group(1) not in " ".join(text.split()):
            fail(f"{page.name}: NAME lacks the summary of man/{program}.h2m")

        # The entries of the page: the tag line after each .TP, rendered.
        tags = " ".join(re.findall(r"^\.TP\n(.+)$", source_page, re.M))
        tags = re.sub(r"\\f[BIRP]|\\&", "", tags).replace("\\-", "-")
        for option in sorted(set(re.findall(r"^ {2,}(--[a-z0-9][a-z0-9-]*)", help_text, re.M))):
            if not re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", tags):
                fail(f"{page.name}: {option} (in --help) is no entry of the page")

        version = run(str(bin_dir / program), "--version").stdout.split()
        if len(version) < 2 or f'"{program} {version[1]}"' not in source_page:
            fail(f"{page.name}: the .TH line does not name version {version[1:2]}")

    # The commands: every one is on the page.
    _, ctl = render(man_dir / "lidarctl.1")
    ctl_help = run(str(bin_dir / "lidarctl"), "--help").stdout
    commands = re.findall(r"^Commands:\n((?:  .*\n| {4,}.*\n)+)", ctl_help, re.M)
    names = re.findall(r"^  ([a-z][a-z-]*(?: [a-z][a-z-]*)?)(?: [A-Z\[-]|  |$)", commands[0] if commands else "", re.M)
    if len(names) < 10:
        fail(f"lidarctl --help: {len(names)} commands found in its Commands: list")
    for name in names:
        if name not in ctl:
            fail(f"lidarctl.1: the command '{name}' is not on the page")
    _, model = render(man_dir / "lidar-model.1")
    model_help = run(str(bin_dir / "lidar-model"), "--help").stdout
    for name in re.findall(r"^Command ([a-z0-9 -]+):$", model_help, re.M):
        if f"Command {name}:" not in model or f"lidar-model {name}" not in model:
            fail(f"lidar-model.1: the command '{name}' has no section on the page")

    if failures:
        return 1
    print(f"manpages.help: {len(PAGES)} pages carry their programs' help")
    return 0


if __name__ == "__main__":
    sys.exit(main())
