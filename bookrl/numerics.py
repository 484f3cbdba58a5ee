"""Which floating-point arithmetic a result was computed with: the CPU's vector extensions.

PyTorch (the policy, pytorch-kinematics) and NumPy (IK, task state) pick their vectorised kernels at
run time from the CPU's extensions, and kernels of different widths round differently in the last bit.
An insertion episode is chaotic at contact, so such a bit grows into a different episode: the same
commit, bank and policy give the same per-episode results only on CPUs of the same vector ISA.
Measured (tests/golden: first 64 conditions of controller_3mm): an AVX-512 Intel CPU and an AVX2 AMD
CPU give the same failure mode in all 64 episodes (nominal and the tiny residual, 22 successes each),
the same episode length in 29 (nominal) and 16 (tiny residual), and not one identical results row (the
nominal's final lead depth differs by 0.23 mm at the median). Rates agree within their sampling error;
per-episode files do not. Every summary records the ISA (`cpu_isa`), and the golden and shipped-policy tests
compare against the results recorded on this ISA.
"""

from __future__ import annotations


def vector_isa() -> str:
    """This machine's vector ISA as PyTorch's CPU dispatch reads it: 'avx512', 'avx2', 'default', ..."""
    import torch

    return str(torch.backends.cpu.get_cpu_capability()).lower().replace(" ", "_")
