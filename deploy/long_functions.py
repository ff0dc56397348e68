#!/usr/bin/python3
"""Lists the functions of the project's C++ files longer than a limit, longest first: for the
rule that shipped code keeps its functions within about 80 lines (CONTRIBUTING.md).

Usage: deploy/long_functions.py [--max N] [--check] [DIR...]
(default: 80 lines; the shipped code: core/ proto/ server/ client/). With --check it exits 1 when
it lists a function: the CTest `long_functions` runs it so.
Run from the repository's root. A function is a brace block opened at namespace or class
level by a line with a parameter list; lambdas and local classes count towards the function
that holds them. Reads the files as text (no parser): a guide for review, not a proof.
"""

import argparse
import os
import re
import sys

_CONTROL = re.compile(r"^\s*(if|for|while|switch|else|do|try|catch)\b")
_SCOPE = re.compile(r"^\s*(namespace|class|struct|union|enum)\b|^\s*extern\s+\"C")
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'')


def _code(line):
    """The line without string literals and // comments."""
    line = _STRING.sub('""', line)
    at = line.find("//")
    return line if at < 0 else line[:at]


def functions(path):
    """(first line, lines, header) of each function of the file."""
    with open(path, encoding="utf-8", errors="replace") as f:
        lines = f.read().split("\n")
    stack = []  # per open brace: "scope", "function" or "block"
    header = ""  # the code since the last ; { or } at scope level
    header_line = 1  # where it starts
    starts = {}
    found = []
    in_comment = False
    for number, raw in enumerate(lines, 1):
        line = raw
        if in_comment:
            end = line.find("*/")
            if end < 0:
                continue
            line, in_comment = line[end + 2 :], False
        line = re.sub(r"/\*.*?\*/", "", line)
        if "/*" in line:
            line, in_comment = line[: line.find("/*")], True
        code = _code(line)
        if code.lstrip().startswith("#"):
            continue
        for char in code + " ":
            at_scope = all(kind == "scope" for kind in stack)
            if char in "{};":
                text = header.strip()
                if char == "{":
                    if at_scope and _SCOPE.search(text) and "(" not in text:
                        kind = "scope"
                    elif at_scope and "(" in text and not _CONTROL.match(text) and not text.endswith("="):
                        kind = "function"
                        starts[len(stack)] = (header_line, text)
                    else:
                        kind = "block"
                    stack.append(kind)
                elif char == "}" and stack:
                    if stack.pop() == "function":
                        first, text = starts.pop(len(stack))
                        found.append((first, number - first + 1, text))
                header = ""
            elif at_scope:
                if not header.strip() and not char.isspace():
                    header_line = number
                header += char
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--max", type=int, default=80, help="the most lines a function may have")
    parser.add_argument("--check", action="store_true", help="exit 1 if a function is listed")
    parser.add_argument("dirs", nargs="*", default=["core", "proto", "server", "client"])
    args = parser.parse_args()
    rows = []
    for top in args.dirs:
        for root, _, names in os.walk(top):
            for name in names:
                if name.endswith((".cc", ".h")):
                    path = os.path.join(root, name)
                    for first, count, text in functions(path):
                        if count > args.max:
                            signature = re.sub(r"\s+", " ", text.split("{")[0]).strip()
                            rows.append((count, f"{path}:{first}", signature[:90]))
    for count, where, signature in sorted(rows, reverse=True):
        print(f"{count:5d}  {where}  {signature}")
    print(f"{len(rows)} functions over {args.max} lines", file=sys.stderr)
    return 1 if args.check and rows else 0


if __name__ == "__main__":
    sys.exit(main())
