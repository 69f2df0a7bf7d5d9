#!/usr/bin/python3
"""docs/architecture.md's library table is made from the CMake targets (issue #17), and the layers hold.

Reads every `ngarig_module(NAME SOURCES ... PUBLIC_LINKS ... PRIVATE_LINKS ...)` in the source tree's
CMakeLists.txt (and util's INTERFACE library), then:
- the table between the markers in docs/architecture.md must be the one this script makes
  (`--write` rewrites it);
- every library links only libraries of the layers below its own (LAYERS), so no module depends on one
  above it: the simulator and the evaluation sit above every production module but the app.

usage: architecture_check.py SOURCE_DIR [--write]
"""
import os
import re
import sys

# Bottom to top. A library may link the ngarig libraries of earlier layers only.
LAYERS = [
    ["ngarig_util"],
    ["ngarig_firmware_iface", "ngarig_mesh"],
    ["ngarig_calib", "ngarig_nga"],
    ["ngarig_acquisition", "ngarig_reconstruction", "ngarig_nga_render"],
    ["ngarig_appliance", "ngarig_sim"],
    ["ngarig_eval"],
    ["ngarig_app"],
]
BEGIN = "<!-- libraries: made by tests/architecture_check.py --write from the CMake targets -->"
END = "<!-- end of libraries -->"


def modules(src):
    found = {}
    for root, dirs, files in os.walk(src):
        dirs[:] = [d for d in dirs if d not in ("build", ".git", "tests", "bench", "node_modules")]
        if "CMakeLists.txt" not in files:
            continue
        path = os.path.join(root, "CMakeLists.txt")
        text = re.sub(r"#[^\n]*", "", open(path).read())
        folder = os.path.relpath(root, src) + "/"
        for m in re.finditer(r"ngarig_module\(\s*(\w+)(.*?)\)\s*$", text, re.S | re.M):
            name, body = m.group(1), m.group(2)
            words = body.split()
            sections, cur = {"SOURCES": [], "PUBLIC_LINKS": [], "PRIVATE_LINKS": []}, None
            for w in words:
                if w in sections:
                    cur = w
                elif cur:
                    sections[cur].append(w)
            found[name] = {"folder": folder, "public": sections["PUBLIC_LINKS"], "private": sections["PRIVATE_LINKS"]}
        for m in re.finditer(r"add_library\(\s*(ngarig_\w+)\s+INTERFACE\s*\)", text):
            links = re.findall(r"target_link_libraries\(\s*" + m.group(1) + r"\s+INTERFACE\s+([^)]*)\)", text)
            found[m.group(1)] = {"folder": folder, "public": " ".join(links).split(), "private": [], "interface": True}
    return found


def table(mods):
    order = [n for layer in LAYERS for n in layer]
    rows = ["| library | folder | PUBLIC links | PRIVATE links |", "|---|---|---|---|"]
    for n in sorted(mods, key=lambda n: (order.index(n) if n in order else len(order), n)):
        m = mods[n]
        pub = ", ".join(f"`{x}`" for x in m["public"]) or "—"
        if m.get("interface"):
            pub = "(header-only, INTERFACE) " + pub
        rows.append(f"| `{n}` | `{m['folder']}` | {pub} | {', '.join(f'`{x}`' for x in m['private']) or '—'} |")
    return "\n".join(rows)


def main():
    if len(sys.argv) not in (2, 3):
        print(__doc__)
        sys.exit(2)
    src = sys.argv[1]
    mods = modules(src)
    problems = []
    layer_of = {n: i for i, layer in enumerate(LAYERS) for n in layer}
    for n, m in sorted(mods.items()):
        if n not in layer_of:
            problems.append(f"{n} ({m['folder']}) is in no layer of this script: place it in LAYERS")
            continue
        for dep in m["public"] + m["private"]:
            if dep.startswith("ngarig_") and dep in layer_of and layer_of[dep] >= layer_of[n]:
                problems.append(f"{n} links {dep}, which is not below it")
    for n in layer_of:
        if n not in mods:
            problems.append(f"{n} is in LAYERS but no CMakeLists.txt defines it")
    doc_path = os.path.join(src, "docs", "architecture.md")
    doc = open(doc_path).read()
    want = table(mods)
    if BEGIN not in doc or END not in doc:
        problems.append(f"{doc_path}: no markers {BEGIN} ... {END}")
    else:
        a, b = doc.index(BEGIN) + len(BEGIN), doc.index(END)
        if doc[a:b].strip() != want:
            if len(sys.argv) == 3 and sys.argv[2] == "--write":
                doc = doc[:a] + "\n" + want + "\n" + doc[b:]
                open(doc_path, "w").write(doc)
                print(f"wrote the table into {doc_path}")
            else:
                problems.append(f"{doc_path}: the library table differs from the CMake targets "
                                f"(run tests/architecture_check.py . --write); it should be:\n{want}")
    print(f"{len(mods)} libraries: " + ", ".join(sorted(mods)))
    for p in problems:
        print("FAIL:", p)
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
