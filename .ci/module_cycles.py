"""Sibling modules that import each other, per crate source directory.

A module's references are every `crate::a::b` and `super::b` path in its
files outside `#[cfg(test)]`, brace groups (`crate::a::{b, c::d}`) included;
two siblings that each reach into the other are a cycle."""
import itertools
import os
import re
import sys

PATH = re.compile(r"\b(crate|super)::((?:[a-z_][a-z0-9_]*::)*)(\{[^}]*\}|[A-Za-z_][A-Za-z0-9_]*)")


def module_of(root, f):
    parts = os.path.relpath(f, root)[:-3].split(os.sep)
    return tuple(parts[:-1] if parts[-1] in ("mod", "lib") else parts)


def references(module, text):
    text = re.sub(r"//[^\n]*", "", text.split("#[cfg(test)]")[0])
    # `super` of any file is the parent of its module (mod.rs included).
    base = {"crate": (), "super": module[:-1]}
    for m in PATH.finditer(text):
        prefix = base[m.group(1)] + tuple(p for p in m.group(2).split("::") if p)
        tail = m.group(3)
        items = tail[1:-1].split(",") if tail.startswith("{") else [tail]
        for item in items:
            first = item.strip().split("::")[0]
            if first and first != "self":
                yield prefix + (first,)
            elif prefix:
                yield prefix


def cycles(root):
    refs = {}
    for d, _, files in os.walk(root):
        for name in files:
            if name.endswith(".rs"):
                f = os.path.join(d, name)
                with open(f) as text:
                    refs[module_of(root, f)] = set(references(module_of(root, f), text.read()))

    def reaches(a, b):
        return any(
            r[: len(b)] == b for m, out in refs.items() if m[: len(a)] == a for r in out
        )

    for a, b in itertools.combinations(sorted(refs), 2):
        if len(a) == len(b) and a[:-1] == b[:-1] and reaches(a, b) and reaches(b, a):
            yield a, b


found = 0
for root in sys.argv[1:]:
    for a, b in cycles(root):
        print(f"{root}: {'::'.join(a)} <-> {'::'.join(b)}")
        found += 1
sys.exit(1 if found else 0)
