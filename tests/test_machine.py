"""foosball_core.machine: the CPU and its speed, printed before every benchmark."""

from __future__ import annotations

import math

from foosball_core.machine import cpu_model, machine_line, reference_ms

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 9B45
flags\t\t: fpu sse sse2 avx avx2 fma avx512f avx512bw avx512_vnni
processor\t: 1
model name\t: AMD EPYC 9B45
flags\t\t: fpu sse sse2 avx avx2 fma avx512f avx512bw avx512_vnni
"""


def test_the_cpu_and_its_vector_extensions_are_read_from_cpuinfo(tmp_path):
    path = tmp_path / 'cpuinfo'
    path.write_text(CPUINFO)
    assert cpu_model(path) == ('AMD EPYC 9B45', ('AVX2', 'AVX-512', 'VNNI'))
    path.write_text(CPUINFO.replace(' avx512f avx512bw avx512_vnni', ''))
    assert cpu_model(path) == ('AMD EPYC 9B45', ('AVX2',))


def test_without_cpuinfo_the_platform_names_the_cpu(tmp_path):
    name, extensions = cpu_model(tmp_path / 'absent')
    assert name and extensions == ()


def test_the_reference_loop_is_timed_and_printed():
    assert 0.0 < reference_ms(repeats=1) < 10_000.0
    line = machine_line()
    assert line.startswith('machine: ') and math.isfinite(
        float(line.split('reference loop ')[1].split(' ms')[0]))
