#!/usr/bin/env python3
"""Import cycles among the crate's modules.

Every `crate::…`, `super::…`, `self::…` (and, in the binary, `catapult::…`) path in a
module's code, `use` trees expanded, outside its `#[cfg(test)] mod tests`, is an edge from
the module to the deepest module the path names. An edge between two modules is lifted to
the two siblings that hold them under their nearest common ancestor (`solver::axisym::
chamber::radial` → `solver::chambers` is the edge `axisym` → `chambers` inside `solver`); an
edge to or from an ancestor (a child using its parent's items, a parent its children) is
the tree itself and is skipped. A cycle is a strongly connected set of siblings.

    python3 scripts/import-cycles.py [PREFIX ...]

prints every module's sibling dependencies and every cycle, and exits 1 if a cycle lies
under one of the PREFIXes (module paths such as `solver` `case` `main`; all if none).
"""
import os
import re
import sys

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")


def module_of(rel):
    """Module path (tuple) of a file under src/: lib modules from (), the binary's from ('main',)."""
    parts = rel[:-3].split(os.sep)
    if parts == ["lib"]:
        return ()
    if parts == ["main"]:
        return ("main",)
    if parts[-1] == "mod":
        parts = parts[:-1]
    if parts[0] == "cli":  # the binary's modules
        parts = ["main"] + parts
    return tuple(parts)


def code_of(text):
    text = re.split(r"\n#\[cfg\(test\)\]\s*\n\s*mod tests", text)[0]
    text = re.sub(r"//[^\n]*", "", text)  # comments and docs
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)  # strings


def expand(tree):
    """`a::{b, c::{d, e}}` → ['a::b', 'a::c::d', 'a::c::e']."""
    tree = re.sub(r"\s+", "", tree)
    m = re.match(r"^(.*?)\{(.*)\}$", tree)
    if not m:
        return [tree]
    prefix, inner = m.group(1), m.group(2)
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        depth += ch == "{"
        depth -= ch == "}"
        cur += ch
    parts.append(cur)
    return [p for part in parts if part for p in expand(prefix + part)]


def paths_in(code):
    out = []
    for m in re.finditer(r"\buse\s+([^;]+);", code):
        out += expand(m.group(1))
    code = re.sub(r"\buse\s+[^;]+;", "", code)
    out += re.findall(r"\b((?:crate|super|self|catapult)(?:::\w+)+)", code)
    return out


def main():
    modules = {}
    for root, _, files in os.walk(SRC):
        for f in files:
            if f.endswith(".rs"):
                path = os.path.join(root, f)
                modules[module_of(os.path.relpath(path, SRC))] = path
    edges = {m: set() for m in modules}
    for mod, path in modules.items():
        binary = mod[:1] == ("main",)
        for p in paths_in(code_of(open(path, encoding="utf-8").read())):
            seg = p.split("::")
            if seg[0] == "crate":
                base = ("main",) if binary else ()
            elif seg[0] == "catapult" and binary:
                base = ()
            elif seg[0] in ("super", "self"):
                base = mod
                while seg and seg[0] in ("super", "self"):
                    base = base[:-1] if seg[0] == "super" else base
                    seg = seg[1:]
                seg = ["_"] + seg
            else:
                continue
            target = base
            for s in seg[1:]:
                if target + (s,) in modules:
                    target = target + (s,)
                else:
                    break
            if target != mod:
                edges[mod].add(target)
    # Lift to siblings.
    sib = {}
    for a, targets in edges.items():
        for b in targets:
            k = 0
            while k < min(len(a), len(b)) and a[k] == b[k]:
                k += 1
            if k == len(a) or k == len(b):
                continue  # ancestor or descendant: the tree itself
            parent = a[:k]
            sib.setdefault(parent, {}).setdefault(a[k], set()).add(b[k])
    prefixes = [tuple(p.split("::")) for p in sys.argv[1:]]
    bad = False
    for parent in sorted(sib):
        graph = sib[parent]
        name = "::".join(parent) or "crate"
        for a in sorted(graph):
            print(f"{name}: {a} -> {', '.join(sorted(graph[a]))}")
        for scc in sccs(graph):
            if len(scc) > 1:
                members = [parent + (m,) for m in scc]
                inside = not prefixes or any(
                    m[: len(p)] == p or p[: len(m)] == m for m in members for p in prefixes
                )
                bad |= inside
                print(f"CYCLE in {name}: {' <-> '.join(sorted(scc))}")
    sys.exit(1 if bad else 0)


def sccs(graph):
    """Tarjan's strongly connected components."""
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
            out.append(comp)

    for v in list(graph):
        if v not in index:
            visit(v)
    return out


if __name__ == "__main__":
    main()
