#!/usr/bin/env python3
"""Checks the import graph of src/: no circle between files, no circle
between modules (folders), and every import between the modules of
LAYERS runs downward; modules of one layer are siblings and import
neither each other nor anything that imports them.

An edge A -> B means a `use` (or an inline `crate::`/`super::`/`gaitq::`
path) in file A names an item defined in file B. `pub use` lines of a
module are its facade: a path through them is followed to the file that
defines the item, and they make no edge of their own. At module level,
among the children of each module (its files, and its folders taken
whole), an import between two files is one between the children that
hold them, so a circle of folders that the files hide (through a `pub
use`, say) shows there. `mod` lines are not imports. Prints the circles
or the upward imports and exits 1 if any.
"""
import os
import re
import sys

# Lowest first; a module may import only from modules of lower rank (or
# from itself). A name with a slash is a folder inside a module: the gRPC
# layer's shared `api` below its `server` and `client`, which are
# siblings. The session entity sits below the storage that keeps it, its
# live life (`live`) above. `devtools` (certificates and tokens for
# development) sits above the service and below the binary's `cli`.
LAYERS = [
    ["kinematics", "sys"],
    ["model"],
    ["sim", "analysis"],
    ["formats", "report", "fhir"],
    ["session"],
    ["storage"],
    ["live"],
    ["grpc", "grpc/api"],
    ["grpc/server", "grpc/client"],
    ["devtools"],
    ["cli"],
]
RANK = {m: i for i, layer in enumerate(LAYERS) for m in layer}

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")


def module_files():
    """Module path (tuple) -> file, for the library (`crate`) and the binary (`bin`)."""
    mods = {}
    for dirpath, _, files in os.walk(ROOT):
        for f in files:
            if not f.endswith(".rs"):
                continue
            full = os.path.join(dirpath, f)
            rel = os.path.relpath(full, ROOT)[:-3].split(os.sep)
            if rel == ["lib"]:
                path = ("crate",)
            elif rel == ["main"]:
                path = ("bin",)
            else:
                if rel[-1] == "mod":
                    rel = rel[:-1]
                root = "bin" if rel[0] == "cli" else "crate"
                path = (root, *rel)
            mods[path] = full
    return mods


def strip_comments(text):
    text = re.sub(r"//[^\n]*", "", text)
    # A visibility path (`pub(in crate::a)`) names a module, imports nothing.
    text = re.sub(r"pub\(in [^)]*\)", "pub", text)
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def expand(tree):
    """`a::{b, c::{d, e}}` -> [['a','b'], ['a','c','d'], ['a','c','e']]."""
    tree = tree.replace(" ", "").replace("\n", "")
    out = []

    def walk(prefix, s):
        depth, start, parts = 0, 0, []
        for i, ch in enumerate(s):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            elif ch == "," and depth == 0:
                parts.append(s[start:i])
                start = i + 1
        parts.append(s[start:])
        for p in parts:
            if not p:
                continue
            if "{" in p:
                head, rest = p.split("{", 1)
                walk(prefix + [x for x in head.split("::") if x], rest[:-1])
            else:
                p = re.sub(r"\bas\b.*$", "", p)
                out.append(prefix + [x for x in p.split("::") if x])

    walk([], tree)
    return out


USE = re.compile(r"(?m)^\s*(pub(?:\([^)]*\))?\s+)?use\s+([^;]+);")
INLINE = re.compile(r"\b(crate|super|gaitq)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")


def parse(mods):
    """Per module: its imports (paths) and its facade (name -> path)."""
    info = {}
    for mod, f in mods.items():
        text = strip_comments(open(f, encoding="utf-8").read())
        # Test modules are left out: they may use anything.
        cut = text.find("#[cfg(test)]")
        if cut >= 0:
            text = text[:cut]
        imports, facade = [], {}
        for m in USE.finditer(text):
            for p in expand(m.group(2)):
                if m.group(1):
                    if p[-1] != "*":
                        facade[p[-1]] = p
                    else:
                        facade.setdefault("*", []).append(p[:-1])
                else:
                    imports.append(p)
        body = USE.sub("", text)
        for m in INLINE.finditer(body):
            imports.append([m.group(1)] + m.group(2).split("::")[1:])
        info[mod] = (imports, facade)
    return info


def absolute(mod, path):
    """A `use` path as a path from a crate root."""
    head, rest = path[0], path[1:]
    is_dir_mod = mods_files[mod].endswith(("mod.rs", "lib.rs", "main.rs"))
    if head == "crate":
        return ("bin",) + tuple(rest) if mod[0] == "bin" else ("crate",) + tuple(rest)
    if head == "gaitq":
        return ("crate",) + tuple(rest)
    if head == "self":
        return mod + tuple(rest)
    if head == "super":
        base = mod[:-1]
        while rest and rest[0] == "super":
            base, rest = base[:-1], rest[1:]
        return base + tuple(rest)
    # A bare path: a child module of this one, or an external crate.
    if mod + (head,) in mods_files:
        return mod + tuple(path)
    return None


def resolve(path, seen=0):
    """The file that defines what `path` names (or None: outside src)."""
    if path is None or seen > 20:
        return None
    cur = path[:1]
    if cur not in mods_files:
        return None
    for i, seg in enumerate(path[1:], start=1):
        if cur + (seg,) in mods_files:
            cur = cur + (seg,)
            continue
        facade = info[cur][1]
        if seg in facade:
            return resolve(absolute(cur, facade[seg]), seen + 1)
        return mods_files[cur] + ("#pb" if seg == "pb" else "")
    return mods_files[cur]


mods_files = module_files()
info = parse(mods_files)
edges = {}
for mod, (imports, _) in info.items():
    src = mods_files[mod]
    for p in imports:
        target = resolve(absolute(mod, p))
        if target and target != src and not target.endswith("#pb"):
            edges.setdefault(src, set()).add(target)

# Tarjan's strongly connected components.
index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]


def strong(v):
    index[v] = low[v] = counter[0]
    counter[0] += 1
    stack.append(v)
    on.add(v)
    for w in edges.get(v, ()):
        if w not in index:
            strong(w)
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
            sccs.append(comp)


sys.setrecursionlimit(10000)
for v in list(mods_files.values()):
    if v not in index:
        strong(v)
file_sccs = sccs


def node_path(f):
    """A file's path under src as module names: `a/b.rs` and `a/b/mod.rs`
    are both (`a`, `b`); `lib.rs` and `main.rs` are the roots."""
    parts = os.path.relpath(f, ROOT).removesuffix(".rs").split(os.sep)
    if parts[-1] == "mod" or parts in (["lib"], ["main"]):
        parts = parts[:-1]
    return tuple(parts)


# The module graph at each level: for an import between two files, the
# two children of their deepest common module (each a file, or a folder
# taken whole) that lead to them; a module's own file (`mod.rs`) is the
# child `.`. A circle among the children of one module is a circle
# between modules, even where the files themselves form none.
levels = {}
for a, targets in edges.items():
    pa = node_path(a)
    for b in targets:
        pb = node_path(b)
        n = 0
        while n < min(len(pa), len(pb)) and pa[n] == pb[n]:
            n += 1
        ca = pa[n] if n < len(pa) else "."
        cb = pb[n] if n < len(pb) else "."
        if ca != cb:
            levels.setdefault(pa[:n], {}).setdefault(ca, set()).add(cb)
file_edges = edges
module_sccs = []
for parent, graph in sorted(levels.items()):
    edges = graph
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]
    for v in sorted(set(graph) | {t for ts in graph.values() for t in ts}):
        if v not in index:
            strong(v)
    where = "/".join(parent) or "src"
    module_sccs += [[f"{where}:{m}" for m in comp] for comp in sccs]
edges = file_edges
n_module_edges = sum(len(t) for g in levels.values() for t in g.values())

rel = lambda f: os.path.relpath(f, os.path.join(ROOT, ".."))
def top(f):
    """The LAYERS key of a file: the longest one its path starts with."""
    parts = os.path.relpath(f, ROOT).removesuffix(".rs").split(os.sep)
    for n in range(len(parts), 0, -1):
        key = "/".join(parts[:n])
        if key in RANK:
            return key
    return parts[0]


upward = []
for a, targets in edges.items():
    for b in targets:
        ta, tb = top(a), top(b)
        if ta != tb and ta in RANK and tb in RANK and RANK[tb] >= RANK[ta]:
            kind = "sibling" if RANK[tb] == RANK[ta] else "upward"
            upward.append((kind, rel(a), rel(b)))

n_edges = sum(len(t) for t in edges.values())
print(
    f"imports: {len(mods_files)} files, {n_edges} file-to-file imports, "
    f"{n_module_edges} module-to-module imports"
)
for comp in file_sccs:
    print("circle of files: " + " <-> ".join(sorted(rel(f) for f in comp)))
for comp in module_sccs:
    print("circle of modules: " + " <-> ".join(sorted(comp)))
for kind, a, b in sorted(upward):
    print(f"{kind}: {a} -> {b}")
if file_sccs or module_sccs or upward:
    sys.exit(1)
print(
    "imports: no circle between files or modules; every import between layers runs downward"
)
