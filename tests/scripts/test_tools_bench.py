#!/usr/bin/python3
"""ctest: tools/bench on one tiny filter of bench_map in --quick mode, into a temporary folder.

Checks what the tool stores (Google Benchmark's JSON for the filtered cases, machine.json with the
CPU, cores, load and git hash), the page it writes from it (the machine, the gmmx-vs-baseline row
with the ratio recomputed here from the stored times), --report from the stored folder, --compare
of two runs, and the errors for an unknown program and a missing folder. No timing is asserted.
Usage: test_tools_bench.py TOOL BENCH_DIR
"""
import json
import os
import re
import subprocess
import sys
import tempfile

TOOL, BENCH_DIR = sys.argv[1], sys.argv[2]
FILTER = "^Sample(/cpu|StdNormal)/"


def check(cond, what):
    if not cond:
        raise SystemExit(f"FAIL: {what}")


def tool(*args, ok=True):
    p = subprocess.run([sys.executable, TOOL, "--bench-dir", BENCH_DIR, *args], capture_output=True, text=True)
    if ok and p.returncode != 0:
        raise SystemExit(f"FAIL: tools/bench {' '.join(args)} exited {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


with tempfile.TemporaryDirectory() as tmp:
    results, doc = os.path.join(tmp, "results"), os.path.join(tmp, "performance.md")
    tool("--programs", "bench_map", "--filter", FILTER, "--quick", "--results", results, "--name", "a", "--doc", doc)
    run_dir = os.path.join(results, "a")
    check(sorted(os.listdir(run_dir)) == ["bench_map.json", "machine.json"], f"result files {os.listdir(run_dir)}")

    with open(os.path.join(run_dir, "bench_map.json")) as f:
        data = json.load(f)
    names = sorted(b["name"] for b in data["benchmarks"])
    check(names == ["Sample/cpu/real_time", "SampleStdNormal/real_time"], f"benchmarks run: {names}")
    check("context" in data and data["context"].get("num_cpus", 0) >= 1, "Google Benchmark context")
    times = {b["name"].split("/real_time")[0]: b["real_time"] for b in data["benchmarks"]}
    check(all(b["time_unit"] == "ms" for b in data["benchmarks"]), "bench_map's sampling cases report ms")

    with open(os.path.join(run_dir, "machine.json")) as f:
        meta = json.load(f)
    check(meta["quick"] is True and meta["filter"] == FILTER, "mode and filter recorded")
    check(meta["machine"]["cores_usable"] >= 1 and meta["machine"]["cpu_model"], "CPU model and cores")
    check(len(meta["load_before"]) == 3 and len(meta["load_after"]) == 3, "load average before and after")
    check(meta["programs"]["bench_map"]["exit_status"] == 0, "exit status recorded")
    check(re.fullmatch(r"[0-9a-f]{40}", meta["git_hash"]) is not None, f"git hash {meta['git_hash']!r}")
    check(re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", meta["date_utc"]) is not None, "date")

    with open(doc) as f:
        page = f.read()
    check(page.startswith("# Performance"), "page title")
    check(meta["machine"]["cpu_model"] in page, "CPU model on the page")
    check(meta["git_hash"][:10] in page, "git hash on the page")
    check("quick" in page, "quick mode stated")
    row = [l for l in page.splitlines() if l.startswith("| bench_map | GMM sampling")]
    check(len(row) == 1, "one gmmx-vs-baseline row for the sampling pair")
    ratio = float(re.search(r"\| ([0-9.e+]+)x \|", row[0]).group(1))
    expected = times["SampleStdNormal"] / times["Sample/cpu"]
    check(abs(ratio - expected) <= 0.01 * expected, f"ratio {ratio} vs stored times {expected}")
    check("`Sample/cpu`" in page and "`SampleStdNormal`" in page, "every case listed")
    check("Programs not in this run: " in page and "bench_em" in page, "programs not run are listed")
    check("bench_em: " not in page, "only cases of the programs run are listed as missing")

    # --report from the stored folder writes the same page.
    doc2 = os.path.join(tmp, "again.md")
    tool("--report", run_dir, "--doc", doc2)
    with open(doc2) as f:
        check(f.read() == page, "--report reproduces the page")

    # --readme: the summary block between the markers gets the summary pairs, the rest is kept.
    readme = os.path.join(tmp, "README.md")
    with open(readme, "w") as f:
        f.write("# x\n\nbefore\n<!-- tools/bench summary: generated from a stored result, do not edit -->\nstale\n"
                "<!-- end of tools/bench summary -->\nafter\n")
    tool("--report", run_dir, "--doc", doc2, "--readme", readme)
    with open(readme) as f:
        text = f.read()
    check("stale" not in text and "before\n" in text and text.endswith("after\n"), "README block replaced, rest kept")
    row = [l for l in text.splitlines() if "std::normal_distribution" in l]
    check(len(row) == 1 and f"| {expected:.3g}x |" in row[0], f"README summary row {row}")
    with open(readme, "w") as f:
        f.write("# no markers\n")
    p = tool("--report", run_dir, "--doc", doc2, "--readme", readme, ok=False)
    check(p.returncode != 0 and "summary block" in p.stderr, "README without markers refused")

    # --compare of two runs: a row per shared case, B / A recomputed from the files.
    tool("--programs", "bench_map", "--filter", FILTER, "--quick", "--results", results, "--name", "b", "--no-doc")
    check(not os.path.exists(os.path.join(tmp, "b.md")), "--no-doc writes nothing")
    out = tool("--compare", run_dir, os.path.join(results, "b")).stdout
    with open(os.path.join(results, "b", "bench_map.json")) as f:
        times_b = {b["name"].split("/real_time")[0]: b["real_time"] for b in json.load(f)["benchmarks"]}
    for case in ("Sample/cpu", "SampleStdNormal"):
        line = [l for l in out.splitlines() if f"`{case}`" in l]
        check(len(line) == 1, f"--compare row for {case}")
        change = float(line[0].rstrip(" |").rsplit("|", 1)[1])
        check(abs(change - times_b[case] / times[case]) <= 0.002 + 0.001 * change, f"--compare change of {case}")
    check("A ratio" in out, "--compare shows the pair's ratios")
    out = tool("--compare", os.path.join(run_dir, "bench_map.json"), os.path.join(results, "b", "bench_map.json")).stdout
    check("`Sample/cpu`" in out, "--compare of two JSON files")

    # Errors name what is wrong.
    p = tool("--programs", "bench_nothing", "--results", results, ok=False)
    check(p.returncode != 0 and "bench_nothing" in p.stderr, "unknown program refused")
    p = tool("--compare", os.path.join(tmp, "none"), run_dir, ok=False)
    check(p.returncode != 0 and "none" in p.stderr, "missing result folder refused")

print("tools/bench: ok")
