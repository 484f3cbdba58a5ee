"""Which floating-point arithmetic a result was computed with: the kernels the CPU's libraries pick.

PyTorch (the policy, pytorch-kinematics, with Intel MKL inside) and NumPy (IK, task state, with OpenBLAS inside)
pick their vectorised kernels at run time, and kernels of different widths round differently in the last bit.
An insertion episode is chaotic at contact, so such a bit grows into a different episode: the same commit, bank
and policy give the same per-episode results only where the libraries run the same kernels.

Measured (tests/golden: first 64 conditions of controller_3mm, nominal and the tiny residual):
- an AVX-512 Intel CPU and an AVX2 AMD EPYC give the same failure mode in all 64 episodes, the same episode
  length in 29 (nominal) and 16 (tiny residual), and not one identical results row (the nominal's final lead
  depth differs by 0.23 mm at the median). Rates agree within their sampling error; per-episode files do not.
- an AMD EPYC with AVX-512 (family 26), where PyTorch dispatches AVX-512 kernels, NumPy's OpenBLAS runs its
  Haswell kernels and MKL runs AVX-512 code only on Intel CPUs: the nominal's 64 rows, and the shipped policies'
  recorded rows, are those of the AVX2 AMD set, none of the Intel set's. The tiny residual trained there is not:
  its training (PyTorch's float32 kernels) takes another path. With PyTorch's AVX2 kernels forced
  (ATEN_CPU_CAPABILITY=avx2) that training reproduces the AVX2 set too; with its scalar ones (default) all 64
  nominal rows change; with OpenBLAS's SkylakeX, Cooperlake or SapphireRapids kernels forced (OPENBLAS_CORETYPE)
  10 of the 64 nominal rows become those of the Intel set.
So the family is named by what was measured to matter: PyTorch's dispatch, OpenBLAS's kernels and the CPU vendor
(for MKL). Every summary records it (`cpu_isa`), and the golden and shipped-policy tests compare against the
results recorded in the same family.
"""

from __future__ import annotations

import functools
import os

# OpenBLAS kernel families (threadpoolctl's "architecture", lower case) of the two measured arithmetic families
OPENBLAS_AVX2 = ("haswell", "zen")
OPENBLAS_AVX512 = ("skylakex", "cooperlake", "sapphirerapids")


@functools.lru_cache(maxsize=1)
def vector_isa() -> str:
    """This machine's arithmetic family: 'avx512' (Intel with AVX-512: PyTorch, MKL and OpenBLAS on AVX-512 kernels),
    'avx2' (AMD with AVX2: all three on AVX2 kernels), or else a name of its parts (PyTorch capability, vendor,
    OpenBLAS kernels, MKL instruction limit), such as 'avx512_amd_haswell'; results are recorded per name."""
    import torch

    cap = str(torch.backends.cpu.get_cpu_capability()).lower().replace(" ", "_")
    vendor, blas = cpu_vendor(), openblas_kernels()
    mkl = os.environ.get("MKL_ENABLE_INSTRUCTIONS", "").lower()  # caps MKL's kernels (none measured)
    if not mkl:
        if cap == "avx512" and vendor == "intel" and blas in OPENBLAS_AVX512:
            return "avx512"
        if cap == "avx2" and vendor == "amd" and blas in OPENBLAS_AVX2:
            return "avx2"
    return "_".join(p for p in (cap, vendor, blas, mkl and f"mkl-{mkl}") if p)


def cpu_vendor() -> str:
    """'intel', 'amd', or the vendor string as the OS gives it (lower case; 'unknown' where it gives none)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("vendor_id"):
                    v = line.split(":", 1)[1].strip()
                    return {"GenuineIntel": "intel", "AuthenticAMD": "amd"}.get(v, v.lower())
    except OSError:
        pass
    import platform

    return platform.processor().lower() or "unknown"


def openblas_kernels() -> str:
    """The kernel family NumPy's OpenBLAS runs ('haswell', 'skylakex', ...; threadpoolctl reads it from the loaded
    library, OPENBLAS_CORETYPE included), or 'noopenblas' where NumPy uses another BLAS."""
    import numpy  # noqa: F401  (loads its BLAS, which threadpoolctl then finds)
    from threadpoolctl import threadpool_info

    blas = [lib for lib in threadpool_info() if lib.get("internal_api") == "openblas"]
    ours = [lib for lib in blas if "numpy" in str(lib.get("filepath", ""))] or blas  # SciPy brings its own copy
    return str(ours[0].get("architecture", "unknown")).lower() if ours else "noopenblas"
