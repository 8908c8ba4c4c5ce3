"""Which float32 kernels a run computes with, and what "bit for bit" means across machines.

A run is the same bit for bit under the same code, the same inputs and the same kernels. torch
picks its kernels by the CPU, so two CPUs can round the same sum differently (README,
"Reproducibility"). Measured with torch 2.13.0's CPU build (oneMKL 2024.2), on the 12 reference
runs of tests/test_reference.py:

- **oneMKL's sgemm_batch** is the kernel that differs. Every matmul of training goes through it
  (`torch.baddbmm`/`torch.bmm` in networks.py; `MKL_VERBOSE=1` shows only SGEMM_BATCH calls, and
  oneDNN runs no primitive). MKL chooses its code by the CPU's vendor and instruction set: the
  tables an AMD AVX-512 EPYC makes differ from those of the machine that made the earlier tables
  of tests/data (its kernels were not recorded) in `td_loss` from the first update (about 1e-6
  relative), as an AMD AVX2 EPYC's did; MKL's own reproducibility mode (`MKL_CBWR=AUTO`) changes
  the dueling runs on one machine. Intel documents one branch that gives the same results on
  Intel *and* non-Intel CPUs, `MKL_CBWR=COMPATIBLE` (SSE2); the ISA branches (`AVX2`, `AVX512`)
  are honoured on Intel CPUs only and mean `AUTO` elsewhere.
- **ATen's vectorized kernels** (relu, its backward, the loss's reductions, the fused Adam) gave
  identical tables with `ATEN_CPU_CAPABILITY=avx2` and `avx512`; `default` (no vector kernels)
  changes `td_loss`. The AVX2 kernels are the same code on every CPU that has AVX2.

`SETTINGS["compatible"]` pins both: the tables are then the same on every x86-64 CPU with AVX2,
by Intel's documentation of the COMPATIBLE branch (checked on one CPU, an AMD EPYC with AVX-512,
natively and with ATen's AVX-512 kernels forced), at a cost in speed (`bench/throughput.py
--kernels native,compatible` there: 0.65× the agent-steps/s at 60 UAV agents, 0.70–0.96×
elsewhere), so it is not the default. numpy (the envs, MSR's arctan) picks its code by the CPU
too and is not pinned: tables made natively on an AVX2-only EPYC were reproduced byte for byte on
the AVX-512 one, MSR runs included. Choose it with the environment variable `MSR_KERNELS=compatible`, which
must be set before torch runs its first operation: `import msr_tutorial` applies it (the CLI, the
notebooks' kernel and pytest import it first); `in_force()` says what a run really used, and every
run's config.json records it (`kernels`).
"""

from __future__ import annotations

import os
import platform

ENV_VAR = "MSR_KERNELS"
"""The environment variable that picks a setting of `SETTINGS` (default: native)."""

SETTINGS = {
    "native": {},
    "compatible": {"MKL_CBWR": "COMPATIBLE", "ATEN_CPU_CAPABILITY": "avx2"},
}
"""Environment variables of each kernel setting: `native` lets torch and MKL choose by the CPU
(fastest); `compatible` makes the tables the same on every x86-64 CPU with AVX2."""

_MKL_BRANCHES = {0: "OFF", 1: "OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3", 8: "SSE4_2", 9: "AVX",
                 10: "AVX2", 12: "AVX512", 14: "AVX512_E1"}
"""oneMKL's `mkl_cbwr_get` codes (mkl_cbwr.h) as the names MKL_CBWR takes (another code is shown as
its number). On a non-Intel CPU an ISA branch reads back as AUTO (2): MKL honours it on Intel only."""


def setting_name() -> str:
    """The setting asked for by `MSR_KERNELS` (a clear error for an unknown one)."""
    name = os.environ.get(ENV_VAR, "").strip().lower() or "native"
    if name not in SETTINGS:
        raise ValueError(f"{ENV_VAR}={os.environ[ENV_VAR]!r} is not a kernel setting; use one of "
                         f"{', '.join(SETTINGS)} (README, 'Reproducibility')")
    return name


APPLIED = "_MSR_KERNELS_APPLIED"
"""Where `apply` notes the variables it set (so that a child process asking for native kernels
does not inherit the compatible ones from its parent)."""

X86_64 = ("x86_64", "AMD64")
"""`platform.machine()` of an x86-64 CPU (Linux and macOS; Windows)."""


def apply() -> None:
    """Put the asked-for setting's variables into the environment, before torch chooses its
    kernels (those the user set stay as they are); with `native`, remove the ones an earlier
    `apply` set in a parent process. Called by `import msr_tutorial`; the compatible kernels exist
    on x86-64 only; an unknown setting is left for `in_force` to report (a clear error when a run
    starts)."""
    try:
        name = setting_name()
    except ValueError:
        return
    if name == "native":
        for key in filter(None, os.environ.pop(APPLIED, "").split(",")):
            if os.environ.get(key) == SETTINGS["compatible"].get(key):
                del os.environ[key]
        return
    if platform.machine() not in X86_64:
        return
    applied = [key for key in SETTINGS[name] if key not in os.environ]
    for key in applied:
        os.environ[key] = SETTINGS[name][key]
    if applied:
        os.environ[APPLIED] = ",".join(applied)


def _mkl_branch() -> str | None:
    """The branch oneMKL computes with (`mkl_cbwr_get`), read from torch's own library; None
    where it cannot be read (no MKL, or a build that does not export it)."""
    import ctypes

    import torch

    for lib in ("libtorch_cpu.so", "libtorch_cpu.dylib", "torch_cpu.dll"):
        path = os.path.join(os.path.dirname(torch.__file__), "lib", lib)
        if os.path.exists(path):
            break
    else:
        return None
    try:
        library = ctypes.CDLL(path)
    except OSError:
        return None
    get = next((getattr(library, n) for n in ("mkl_serv_cbwr_get", "mkl_cbwr_get") if hasattr(library, n)), None)
    if get is None:
        return None
    get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
    code = get(-1)  # MKL_CBWR_ALL: the branch and the STRICT flag
    if code < 0:
        return None
    branch = _MKL_BRANCHES.get(code & 0xFFFF, str(code & 0xFFFF))
    return branch + (",STRICT" if code & 0x10000 else "")


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what `platform` says."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def in_force() -> dict:
    """The kernels this process computes with: the setting, ATen's CPU capability, the BLAS
    and MKL's branch, torch's and numpy's versions and the CPU (recorded in every run's config.json).
    The setting reads `compatible (not in force)` where its kernels are not the ones in use (torch
    ran before the variables were set, one was set to something else by hand, or not x86-64)."""
    import numpy
    import torch

    name, capability = setting_name(), torch.backends.cpu.get_cpu_capability()
    blas = "mkl" if torch.backends.mkl.is_available() else "other"
    branch = _mkl_branch() if blas == "mkl" else None
    if name == "compatible" and not (capability == "AVX2" and (branch or "").split(",")[0] == "COMPATIBLE"):
        name = "compatible (not in force)"
    return {"setting": name, "cpu_capability": capability, "blas": blas, "mkl_branch": branch,
            "torch": torch.__version__, "numpy": numpy.__version__, "machine": platform.machine(), "cpu": cpu_model()}


def same_results(a: dict | None, b: dict | None) -> bool:
    """Whether runs made with kernels `a` and `b` (two `in_force()` records) give the same tables
    bit for bit: both under the compatible kernels of one torch version, or both on the same
    CPU model with the same capability, BLAS branch and torch. Runs that recorded nothing (made
    before the record) count as the same as each other only."""
    if a is None or b is None:
        return a is b
    a, b = _comparable(a), _comparable(b)
    keys = ("setting", "cpu_capability", "blas", "mkl_branch", "torch", "numpy", "machine")
    if a.get("setting") == b.get("setting") == "compatible":
        return all(a.get(k) == b.get(k) for k in keys)
    return all(a.get(k) == b.get(k) for k in (*keys, "cpu"))


def _comparable(k: dict) -> dict:
    """A kernels record with torch's version without its build tag (2.13.0+cpu and a CUDA build's
    2.13.0 have the same CPU kernels) and x86-64 under one name (Windows says AMD64)."""
    machine = "x86_64" if k.get("machine") in X86_64 else k.get("machine")
    return {**k, "torch": str(k.get("torch")).split("+")[0], "machine": machine}


def describe(k: dict) -> str:
    """One line: 'AVX512 on AMD EPYC, MKL branch OFF (native kernels)'."""
    mkl = f"MKL branch {k['mkl_branch']}" if k.get("mkl_branch") else f"BLAS {k.get('blas')}"
    return f"{k.get('cpu_capability')} on {k.get('cpu')}, {mkl}, torch {k.get('torch')} ({k.get('setting')} kernels)"
