#!/usr/bin/env python3
"""Checks the include direction of the layout (DESIGN: kernels/ <- fallback/ <- runtime/ <- pipeline/).

  kernels/            includes only kernels/
  runtime/*_types.h   the kernels' contract types: includes only kernels/ and other runtime/*_types.h
  fallback/           includes only kernels/, fallback/ and the contract types runtime/*_types.h
  runtime/            never pipeline/; its public headers (runtime/*.h) never fallback/
  pipeline/           never fallback/, kernels/ or OpenCL headers; the onboard side (pipeline/*.h|cpp,
                      onboard/, mapping/, map/, planner/) never the harness side (sim/, explore/,
                      replay/, ros/)

Usage: check_layering.py [ROOT]  (exit 1 and one line per violation)
       check_layering.py --self-test  (each rule catches a planted violation)
"""
import pathlib
import re
import sys
import tempfile

INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')
ONBOARD = ("onboard/", "mapping/", "map/", "planner/")
HARNESS = ("pipeline/sim/", "pipeline/explore/", "pipeline/replay/", "pipeline/ros/")
SOURCES = (".h", ".hpp", ".cpp", ".cl")


def is_contract(target):
    return target.startswith("runtime/") and target.endswith("_types.h") and "/" not in target[len("runtime/"):]


def violation(rel, target, angle):
    """Why rel (a path under the root) may not include target, or None."""
    layer = rel.split("/", 1)[0]
    if layer == "kernels":
        if not angle and not target.startswith("kernels/"):
            return "kernels/ includes only kernels/"
    elif layer == "fallback":
        if not angle and not (target.startswith(("kernels/", "fallback/")) or is_contract(target)):
            return "fallback/ includes only kernels/, fallback/ and runtime/*_types.h"
    elif layer == "runtime":
        if is_contract(rel):
            if not angle and not (target.startswith("kernels/") or is_contract(target)):
                return "runtime/*_types.h includes only kernels/ and runtime/*_types.h"
        elif not angle and target.startswith("pipeline/"):
            return "runtime/ never includes pipeline/"
        elif rel.endswith(".h") and not angle and target.startswith("fallback/"):
            return "a runtime/ public header never includes fallback/"
    elif layer == "pipeline":
        if angle and target.startswith("CL/"):
            return "pipeline/ never includes OpenCL (runtime/ wraps it)"
        if not angle and target.startswith(("fallback/", "kernels/")):
            return "pipeline/ includes runtime/, never fallback/ or kernels/"
        inner = rel[len("pipeline/"):]
        onboard = "/" not in inner or inner.startswith(ONBOARD)
        if onboard and not angle and target.startswith(HARNESS):
            return "the onboard side of pipeline/ never includes the harness side"
    return None


def check(root):
    root = pathlib.Path(root)
    problems = []
    for layer in ("kernels", "fallback", "runtime", "pipeline"):
        for path in sorted((root / layer).rglob("*")):
            if path.suffix not in SOURCES or not path.is_file():
                continue
            rel = path.relative_to(root).as_posix()
            for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                why = violation(rel, m.group(2), m.group(1) == "<")
                if why:
                    problems.append(f"{rel}:{n}: includes {m.group(2)}: {why}")
    return problems


def self_test():
    planted = {
        "kernels/a.h": '#include "runtime/runtime.h"',
        "fallback/b.h": '#include "runtime/raytrace.h"',
        "runtime/c_types.h": '#include "runtime/runtime.h"',
        "runtime/d.h": '#include "fallback/em_step.h"',
        "runtime/e.cpp": '#include "pipeline/gmm.h"',
        "pipeline/f.cpp": '#include "fallback/raytrace.h"',
        "pipeline/g.cpp": "#include <CL/opencl.hpp>",
        "pipeline/mapping/h.cpp": '#include "pipeline/sim/lidar.h"',
        "pipeline/i.h": '#include "pipeline/explore/explorer.h"',
    }
    allowed = {
        "kernels/ok.cl": '#include "kernels/common.h"',
        "fallback/ok.cpp": '#include "fallback/ok.h"\n#include "runtime/raytrace_types.h"\n#include <tbb/parallel_for.h>',
        "runtime/ok_types.h": '#include "kernels/raytrace.h"\n#include "runtime/gmm_sample_types.h"\n#include <Eigen/Core>',
        "runtime/ok.cpp": '#include "fallback/raytrace.h"',
        "runtime/ok.h": '#include "runtime/raytrace_types.h"',
        "pipeline/sim/ok.cpp": '#include "pipeline/map/local_grid.h"',
        "pipeline/explore/ok.cpp": '#include "pipeline/sim/lidar.h"',
    }
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        for rel, text in {**planted, **allowed}.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_text(text + "\n")
        flagged = {p.split(":", 1)[0] for p in check(root)}
    for rel in planted:
        if rel not in flagged:
            print(f"self-test: {rel} ({planted[rel]}) was not flagged")
            failed = True
    for rel in allowed:
        if rel in flagged:
            print(f"self-test: {rel} was flagged but is allowed")
            failed = True
    return 1 if failed else 0


def main(argv):
    if argv[1:] == ["--self-test"]:
        return self_test()
    root = argv[1] if len(argv) > 1 else pathlib.Path(__file__).resolve().parents[2]
    problems = check(root)
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
