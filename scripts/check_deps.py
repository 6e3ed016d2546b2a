#!/usr/bin/env python3
"""Checks that the link graph declared in CMakeLists.txt is the include graph.

For every module src/pprnet/<m>/, the modules its sources include
(`#include "pprnet/<other>/..."`) must be exactly the pprnet_<other> entries
of its `pprnet_module(<m> ... DEPS ...)` line, and the third-party headers it
includes must be exactly the wrapped third-party entries of that line (see
THIRD_PARTY). The include graph must have no cycle. Prints every difference
and exits 1 when there is one, 0 otherwise.

  scripts/check_deps.py [REPO_ROOT]          (CTest: check_deps)
"""
import pathlib
import re
import sys

# Third-party headers whose dependency a module must declare itself, and the
# DEPS entries that satisfy it (any one of them). Eigen, nlohmann-json, fmt
# and spdlog come with pprnet_core to every module and are not checked.
THIRD_PARTY = {
    "torch": (re.compile(r"^(torch|ATen|c10)/"), {"pprnet_torch"}),
    "bullet": (re.compile(r"^(btBullet|Bullet|LinearMath|HACD)"), {"pprnet_bullet"}),
    "embree": (re.compile(r"^embree\d/"), {"pprnet_embree"}),
    "assimp": (re.compile(r"^assimp/"), {"pprnet_assimp"}),
    "opencv": (re.compile(r"^opencv2/"), {"pprnet_opencv"}),
    "httplib": (re.compile(r"^httplib\.h$"), {"pprnet_httplib"}),
    "png": (re.compile(r"^png\.h$"), {"PNG::PNG"}),
    "nanoflann": (re.compile(r"^nanoflann\.hpp$"), {"nanoflann::nanoflann", "pprnet_nanoflann"}),
}
SOURCE_SUFFIXES = {".h", ".hpp", ".cpp", ".cu", ".cuh"}
PPRNET_INCLUDE = re.compile(r'^\s*#\s*include\s+"pprnet/([a-z0-9_]+)/')
SYSTEM_INCLUDE = re.compile(r"^\s*#\s*include\s+<([^>]+)>")
MODULE_LINE = re.compile(r"pprnet_module\(\s*([a-z0-9_]+)([^)]*)\)", re.S)


def declared(cmake_text):
    """{module: set of DEPS entries} from the pprnet_module(...) calls."""
    text = re.sub(r"#[^\n]*", "", cmake_text)
    out = {}
    for m in MODULE_LINE.finditer(text):
        args = m.group(2).split()
        deps = args[args.index("DEPS") + 1:] if "DEPS" in args else []
        out[m.group(1)] = set(deps)
    return out


def included(module_dir):
    """(modules included, third-party keys included) by a module's sources."""
    mods, third = set(), set()
    for f in sorted(module_dir.rglob("*")):
        if f.suffix not in SOURCE_SUFFIXES or not f.is_file():
            continue
        for line in f.read_text(encoding="utf-8", errors="replace").splitlines():
            m = PPRNET_INCLUDE.match(line)
            if m:
                mods.add(m.group(1))
                continue
            m = SYSTEM_INCLUDE.match(line)
            if m:
                for key, (pattern, _) in THIRD_PARTY.items():
                    if pattern.search(m.group(1)):
                        third.add(key)
    mods.discard(module_dir.name)
    return mods, third


def find_cycle(graph):
    """One cycle of the graph as a list of nodes, or None."""
    state = {}
    stack = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                c = visit(d)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent.parent)
    decl = declared((root / "CMakeLists.txt").read_text(encoding="utf-8"))
    src = root / "src" / "pprnet"
    problems = []
    graph = {}
    for d in sorted(p for p in src.iterdir() if p.is_dir()):
        name = d.name
        mods, third = included(d)
        graph[name] = mods
        if name not in decl:
            problems.append(f"{name}: src/pprnet/{name}/ has no pprnet_module({name} ...) line")
            continue
        deps = decl[name]
        linked = {x[len("pprnet_"):] for x in deps if x.startswith("pprnet_")}
        linked = {x for x in linked if (src / x).is_dir()}
        for m in sorted(mods - linked):
            problems.append(f"{name}: includes pprnet/{m}/ but its DEPS lack pprnet_{m}")
        for m in sorted(linked - mods):
            problems.append(f"{name}: DEPS name pprnet_{m} but no source includes pprnet/{m}/")
        for key, (_, targets) in sorted(THIRD_PARTY.items()):
            has = bool(deps & targets)
            if key in third and not has:
                problems.append(f"{name}: includes {key} headers but its DEPS lack "
                                f"{' or '.join(sorted(targets))}")
            if has and key not in third:
                problems.append(f"{name}: DEPS name {' / '.join(sorted(deps & targets))} "
                                f"but no source includes {key} headers")
    for name in sorted(set(decl) - set(graph)):
        problems.append(f"{name}: pprnet_module({name} ...) has no src/pprnet/{name}/")
    cycle = find_cycle(graph)
    if cycle:
        problems.append("include cycle: " + " -> ".join(cycle))
    for p in problems:
        print("check_deps: " + p)
    if problems:
        print(f"check_deps: {len(problems)} difference(s) between CMakeLists.txt DEPS and the "
              "includes of src/pprnet/")
        return 1
    print(f"check_deps: {len(graph)} modules, DEPS match the includes, no cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
