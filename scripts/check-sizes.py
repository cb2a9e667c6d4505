#!/usr/bin/env python3
"""The tree's size limits: no source file over 800 lines and no function over 120 lines
outside tests, unless the file says why in one line.

A file may exceed the line limit with a comment "size-exception: <reason>" in its first 30
lines; a function may exceed the function limit with "size-exception: <reason>" on one of
the 3 lines above its first line. Functions are found as the project writes them:
namespaces are not indented, so a definition starts at column 0 and ends at the first "}"
at column 0 after it. Exit status 1 lists every violation."""
import pathlib
import re
import sys

MAX_FILE_LINES = 800
MAX_FUNCTION_LINES = 120
DIRS = ["core", "model", "drivers", "proto", "config", "mqtt", "daemon", "tools", "bench"]
NOT_A_FUNCTION = re.compile(
    r"^((public|private|protected)\s*:|(namespace|struct|class|enum|union|extern)\b|"
    r"template\s*<[^>]*>\s*(struct|class)\b)")


def functions(lines):
    i = 0
    while i < len(lines):
        line = lines[i]
        if line and not line[0].isspace() and not line.startswith(("//", "#", "}")) \
                and not NOT_A_FUNCTION.match(line):
            # The signature may span lines; it ends with "{" at the end of a line.
            j = i
            sig = line
            while not sig.rstrip().endswith(("{", ";", "}")) and j + 1 < len(lines) and j - i < 8:
                j += 1
                sig += lines[j]
            if sig.rstrip().endswith("{") and "(" in sig and "=" not in sig.split("(")[0]:
                k = j + 1
                while k < len(lines) and not lines[k].startswith("}"):
                    k += 1
                yield i, k, sig.split("(")[0].split()[-1] if sig.split("(")[0].split() else "?"
                i = k + 1
                continue
        i += 1


def main(root):
    bad = []
    for d in DIRS:
        for path in sorted((root / d).rglob("*")):
            if path.suffix not in (".cpp", ".hpp", ".in") or "build" in path.parts:
                continue
            lines = path.read_text(encoding="utf-8", errors="replace").split("\n")
            rel = path.relative_to(root)
            if len(lines) > MAX_FILE_LINES and not any(
                    "size-exception:" in l for l in lines[:30]):
                bad.append(f"{rel}: {len(lines)} lines (limit {MAX_FILE_LINES})")
            for start, end, name in functions(lines):
                n = end - start + 1
                if n > MAX_FUNCTION_LINES and not any(
                        "size-exception:" in l for l in lines[max(0, start - 3):start]):
                    bad.append(f"{rel}:{start + 1}: function {name} is {n} lines "
                               f"(limit {MAX_FUNCTION_LINES})")
    for b in bad:
        print(b)
    if bad:
        print(f"{len(bad)} size violation(s); split them, or say why in the file "
              "(\"size-exception: <reason>\")")
        return 1
    print("sizes: every file and function within the limits (or with its reason)")
    return 0


if __name__ == "__main__":
    sys.exit(main(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()))
