"""No import circles between sibling modules inside a crate: for every module folder of every
workspace crate, the graph "module A names module B" (`crate::b`, `super::b`, or `b` inside a
`use crate::{...}` group) among that folder's children has no cycle. Crate arrows are checked by
Cargo and test_architecture.py; this checks the arrows inside crates, which Rust allows to
loop (the structure issue found circles in `schema`, `sim` and `serve/api`, and the daemon's
`cli` ↔ `collect` ↔ `tools`)."""
import os
import re
import tomllib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def crate_src_dirs():
    with open(os.path.join(ROOT, "Cargo.toml"), "rb") as f:
        members = tomllib.load(f)["workspace"]["members"]
    for m in members:
        src = os.path.join(ROOT, m, "src")
        if os.path.isdir(src):
            yield m, src


def children(folder):
    """The modules directly in `folder`: name -> their source files (a folder's, recursively)."""
    out = {}
    for name in sorted(os.listdir(folder)):
        p = os.path.join(folder, name)
        if name.endswith(".rs") and name not in ("lib.rs", "main.rs", "mod.rs"):
            out.setdefault(name[:-3], []).append(p)
        elif os.path.isdir(p):
            files = [os.path.join(d, f) for d, _, fs in os.walk(p) for f in fs if f.endswith(".rs")]
            if files:
                out.setdefault(name, []).extend(files)
    return out


def code(path):
    with open(path) as f:
        return re.sub(r"//[^\n]*", "", f.read())


def edges(folder, module_path):
    """`module_path` is how the crate names `folder` (`crate::` or `crate::serve::api::`)."""
    mods = children(folder)
    out = {m: set() for m in mods}
    for m, files in mods.items():
        for path in files:
            text = code(path)
            # A sibling is reached as super::x from a file at the folder's top, and as
            # super::super::x (or the full path) from deeper; `crate::` paths name it fully.
            depth_ok = os.path.dirname(path) == os.path.join(folder, m) or path.endswith(f"/{m}.rs")
            for other in mods:
                if other == m:
                    continue
                pats = [re.escape(module_path) + re.escape(other) + r"\b"]
                if depth_ok:
                    pats.append(r"\bsuper::" + re.escape(other) + r"\b")
                if any(re.search(p, text) for p in pats):
                    out[m].add(other)
            for group in re.findall(re.escape(module_path.rstrip(":")) + r"::\{([^}]*)\}", text):
                out[m].update(n for n in re.findall(r"\b(\w+)\b", group) if n in mods and n != m)
    return out


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def module_folders(src):
    """Every folder of modules under `src`, with the path the crate names it by."""
    for d, _, _ in os.walk(src):
        rel = os.path.relpath(d, src)
        yield d, "crate::" if rel == "." else "crate::" + rel.replace(os.sep, "::") + "::"


def test_no_import_circles_inside_any_crate():
    found = {}
    for crate, src in crate_src_dirs():
        for folder, path in module_folders(src):
            for c in cycles(edges(folder, path)):
                found.setdefault(f"{crate}: {os.path.relpath(folder, ROOT)}", []).append(c)
    assert not found, f"modules that import each other in a circle: {found}"


def test_the_check_sees_a_circle():
    """The checker itself: a planted a → b → a loop is found, a one-way arrow is not."""
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
