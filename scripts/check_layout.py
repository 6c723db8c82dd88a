#!/usr/bin/env python3
"""The shape of the code, checked: no import loop between the files of a
crate, no source file over 800 lines, no crate that depends on one
downstream of it.

    scripts/check_layout.py [--report]

A file *imports* another when it names a module of its crate that lives in
that file, by a `use` or by a path in the code (`crate::a::b`, `super::x`,
`self::y`, or a child module's name); declaring a child (`mod x;`) and
re-exporting nothing is not an import. A loop is a cycle of such imports,
of any length; a `pub use` (a re-export, the facade of a crate or a
folder) is not an import. Test files (`tests/`, `benches/`, `examples/`, `fuzz/`) and
`#[cfg(test)]` modules count for loops but not for the size limit.
Exits 1 and says what is wrong when a rule is broken; `--report` prints the
files by size and the import graph's edges as well.
"""

import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIMIT = 800
# The one-way flow: a crate may depend only on crates before it here.
ORDER = [
    "heatseek-mesh",
    "heatseek-spectral",
    "heatseek-descriptor",
    "heatseek-render",
    "heatseek-extrinsic",
    "heatseek-store",
    "heatseek-index",
    "heatseek-ingest",
    "heatseek-server",
    "heatseek-eval",
    "heatseek",
]


def crates():
    """(name, src dir, Cargo.toml) of every workspace crate."""
    out = []
    for toml in [ROOT / "Cargo.toml"] + sorted(ROOT.glob("crates/*/Cargo.toml")):
        text = toml.read_text()
        m = re.search(r'^\[package\][^\[]*?^name\s*=\s*"([^"]+)"', text, re.M | re.S)
        if not m:
            continue
        out.append((m.group(1), toml.parent / "src", toml))
    return out


def module_files(src):
    """Map module path (tuple) → file, for a crate's src dir."""
    mods = {}
    for f in src.rglob("*.rs"):
        rel = f.relative_to(src).with_suffix("")
        parts = list(rel.parts)
        if parts in (["lib"], ["main"]):
            path = ()
        elif parts[-1] == "mod":
            path = tuple(parts[:-1])
        else:
            path = tuple(parts)
        mods[path] = f
    # `#[path = ...]` modules (migrations) are outside src; read lib.rs-like
    # declarations for them.
    for path, f in list(mods.items()):
        text = f.read_text()
        for m in re.finditer(r'#\[path\s*=\s*"([^"]+)"\]\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+(\w+)\s*;', text):
            target = (f.parent / m.group(1)).resolve()
            if target.exists():
                mods[path + (m.group(2),)] = target
    return mods


def strip(text):
    """Code without comments and string literals (roughly)."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r'r#*"(?:.|\n)*?"#*', '""', text)
    text = re.sub(r'"(?:\\.|[^"\\])*"', '""', text)
    return text


def imports(path, text, mods):
    """Module paths that the file at module `path` names (re-exports, `pub
    use`, are a crate's or a folder's facade, not a use, and do not count)."""
    found = set()
    code = strip(text)
    code = re.sub(r"\bpub(?:\([^)]*\))?\s+use\b[^;]*;", "", code)
    children = {m[-1] for m in mods if len(m) == len(path) + 1 and m[: len(path)] == path}
    # Every path-like sequence of identifiers.
    for m in re.finditer(r"\b((?:crate|super|self|[a-z_][a-z0-9_]*)(?:::[A-Za-z_][A-Za-z0-9_]*)+)", code):
        segs = m.group(1).split("::")
        base = list(path)
        if segs[0] == "crate":
            base, segs = [], segs[1:]
        elif segs[0] in ("super", "self"):
            while segs and segs[0] in ("super", "self"):
                if segs[0] == "super":
                    base = base[:-1]
                segs = segs[1:]
        elif segs[0] in children:
            pass
        else:
            continue
        # the longest module prefix that names a file
        cand = tuple(base)
        best = None
        for s in segs:
            cand = cand + (s,)
            if cand in mods:
                best = cand
        if best is None and segs and segs[0] == "" :
            continue
        if best is None:
            best = tuple(base)
        if best != path and best in mods:
            found.add(best)
    # `use super::{a, b::c}` groups
    for m in re.finditer(r"\buse\s+((?:crate|super|self)(?:::\w+)*)::\{([^;]*)\};", code, re.S):
        head = m.group(1).split("::")
        base = list(path) if head[0] != "crate" else []
        for h in head[1:] if head[0] == "crate" else head:
            if h == "super":
                base = base[:-1]
            elif h == "self":
                pass
            else:
                base.append(h)
        for item in re.split(r"[,{}\s]+", m.group(2)):
            item = item.split("::")[0]
            if not item or item == "self":
                continue
            cand = tuple(base) + (item,)
            if cand in mods:
                if cand != path:
                    found.add(cand)
            elif tuple(base) in mods and tuple(base) != path:
                # an item of the module `base` itself
                found.add(tuple(base))
    return found


def cycles(graph):
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def is_test(f):
    parts = f.relative_to(ROOT).parts
    return any(p in ("tests", "benches", "examples", "fuzz") for p in parts)


def code_lines(text):
    """Lines outside `#[cfg(test)] mod … { … }` blocks."""
    m = re.search(r"#\[cfg\(test\)\]\s*mod\s+\w+\s*\{", text)
    if not m:
        return text.count("\n") + 1
    return text[: m.start()].count("\n") + 1


def main():
    report = "--report" in sys.argv
    problems = []
    all_sizes = []
    names = [c[0] for c in crates()]
    for name, src, toml in crates():
        mods = module_files(src)
        graph = {}
        for path, f in mods.items():
            text = f.read_text()
            graph[f] = {mods[p] for p in imports(path, text, mods) if mods[p] != f}
            if not is_test(f):
                n = code_lines(text)
                all_sizes.append((n, f))
                if n > LIMIT:
                    problems.append(f"{f.relative_to(ROOT)}: {n} lines (the limit is {LIMIT})")
        for comp in cycles(graph):
            files = " ↔ ".join(sorted(str(f.relative_to(ROOT)) for f in comp))
            problems.append(f"import loop in {name}: {files}")
        if report:
            for f, deps in sorted(graph.items()):
                for d in sorted(deps):
                    print(f"{f.relative_to(ROOT)} -> {d.relative_to(ROOT)}")
        # the one-way flow between crates
        deps = re.findall(r"^(heatseek-[a-z]+)\s*(?:\.workspace|=)", toml.read_text(), re.M)
        if name in ORDER:
            for d in deps:
                if d in ORDER and ORDER.index(d) >= ORDER.index(name):
                    problems.append(f"{name} depends on {d}, which comes after it in the data's flow")
        else:
            problems.append(f"crate {name} is not in scripts/check_layout.py's ORDER")
    if report:
        for n, f in sorted(all_sizes, reverse=True)[:25]:
            print(f"{n:6} {f.relative_to(ROOT)}")
    for p in problems:
        print(p)
    if problems:
        sys.exit(1)
    print(f"layout ok: {len(names)} crates, no import loop, no source file over {LIMIT} lines")


if __name__ == "__main__":
    main()
