#!/usr/bin/python3
"""Checks a portable (GMMX_NATIVE=OFF, x86-64-v2) binary for AVX code that every CPU might run.

In such a build only the CPU fallback's avx2 and avx512 variants (cmake/GmmxIsa.cmake) may use ymm or
zmm registers, and only inside functions private to the variant: its entry points in namespace
gmmx::fallback::isa_avx2 / isa_avx512, and local (non-global) symbols, which are the variant's own
copies of inline and template functions. A global function outside those namespaces with AVX code
is one the final link took from a variant for all callers: it would fault on a CPU without AVX.

Usage: check_isa_leaks.py BINARY...   (exit status 1 and the offending functions when any leaks)
"""
import re
import subprocess
import sys

FUNCTION = re.compile(r"^[0-9a-f]+ <(.+)>:$")
WIDE = re.compile(r"%[yz]mm\d+")
ISA_NAMESPACES = ("8isa_avx2", "10isa_avx512")


def wide_functions(binary):
    """Names of the functions whose code uses ymm or zmm registers."""
    out = subprocess.run(["objdump", "-d", "--no-show-raw-insn", binary], capture_output=True, text=True, check=True).stdout
    found, current = set(), None
    for line in out.splitlines():
        m = FUNCTION.match(line)
        if m:
            current = m.group(1)
        elif current and WIDE.search(line):
            found.add(current)
    return found


def global_functions(binary):
    """Defined global or weak function symbols (mangled)."""
    out = subprocess.run(["nm", "--defined-only", binary], capture_output=True, text=True, check=True).stdout
    names = set()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1] in ("T", "W", "i"):
            names.add(parts[2])
    return names


def leaks(binary):
    wide = wide_functions(binary)
    return sorted(n for n in wide & global_functions(binary) if not any(ns in n for ns in ISA_NAMESPACES)), len(wide)


def main():
    failed = False
    for binary in sys.argv[1:]:
        bad, wide = leaks(binary)
        print(f"{binary}: {wide} functions with AVX code, {len(bad)} global ones outside the ISA variants")
        for n in bad:
            demangled = subprocess.run(["c++filt", n], capture_output=True, text=True).stdout.strip()
            print(f"  leak: {demangled}")
        failed = failed or bool(bad) or wide == 0
        if wide == 0:
            print(f"  {binary}: no AVX code at all: the avx2 variant is missing")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
