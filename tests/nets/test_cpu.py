"""native_bf16: read from /proc/cpuinfo's flags (fake files here)."""

from specdepth.nets.cpu import native_bf16


def test_flags_decide(tmp_path):
    amx = tmp_path / "amx"
    amx.write_text("processor\t: 0\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n")
    emulated = tmp_path / "emulated"
    emulated.write_text("processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512bw avx512_vnni\n")
    no_flags = tmp_path / "none"
    no_flags.write_text("processor\t: 0\n")
    assert native_bf16(amx) is True
    assert native_bf16(emulated) is False
    assert native_bf16(no_flags) is None and native_bf16(tmp_path / "missing") is None
