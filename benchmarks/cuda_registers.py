"""Registers per thread of the CUDA builds of the hot kernels, without a GPU.

    python -m benchmarks.cuda_registers --arch 90

Warp compiles each module ahead of time for the given architecture with NVRTC
(``wp.compile_aot_module``; NVRTC ships with the warp-lang wheel, no driver needed). The count
is read from the cubin: the ``EIATTR_REGCOUNT`` attribute of its ``.nv.info`` sections. The
registers decide how many warps an SM keeps resident (65 536 registers per SM on sm_90: 64
registers per thread allow 32 warps of the 64), and resident warps hide the latency of the
pair loop's neighbour gathers, which bounds the dense bed on the GPU. This is a static
figure: it predicts occupancy, not speed; gpu_pair_tuning measures the speed.

Kernels: the dense bed's pair kernel (full list, uniform), the same without ``uniform``, its
wall kernel, the fused wall + pair kernel, each with register caps 64 and 96, and the default
screw's fibre kernels (per-node bond kernel, the per-block and the per-warp kernel).
"""

from __future__ import annotations

import argparse
import struct
import tempfile
from pathlib import Path

from benchmarks.common import write_result

BENCH = "cuda_registers"
EIATTR_REGCOUNT = 0x2F
EIFMT_SVAL = 4


def _sections(data: bytes) -> list[tuple[str, int, int, int, int]]:
    """(name, type, offset, size, link) of every section of a 64-bit little-endian ELF."""
    shoff = struct.unpack_from("<Q", data, 0x28)[0]
    entsize, count, names_index = struct.unpack_from("<HHH", data, 0x3A)
    raw = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * entsize) for k in range(count)]
    names_offset = raw[names_index][4]

    def name(at: int) -> str:
        start = names_offset + at
        return data[start : data.index(b"\0", start)].decode()

    return [(name(r[0]), r[1], r[4], r[5], r[6]) for r in raw]


def register_counts(cubin: Path) -> dict[str, int]:
    """Kernel symbol -> registers per thread, from the cubin's EIATTR_REGCOUNT entries."""
    data = cubin.read_bytes()
    sections = _sections(data)
    symtab = next(s for s in sections if s[1] == 2)  # SHT_SYMTAB
    strtab = sections[symtab[4]]
    symbols = []
    for k in range(symtab[3] // 24):
        at = strtab[2] + struct.unpack_from("<I", data, symtab[2] + 24 * k)[0]
        symbols.append(data[at : data.index(b"\0", at)].decode())
    counts = {}
    for name, _typ, offset, size, _link in sections:
        if not name.startswith(".nv.info"):
            continue
        p = offset
        while p < offset + size:
            fmt, attr = data[p], data[p + 1]
            if fmt != EIFMT_SVAL:  # fixed-size entries: NVAL 2 bytes, BVAL/HVAL 4
                p += 2 if fmt == 1 else 4
                continue
            length = struct.unpack_from("<H", data, p + 2)[0]
            if attr == EIATTR_REGCOUNT:
                function, registers = struct.unpack_from("<II", data, p + 4)
                counts[symbols[function]] = registers
            p += 4 + length
    return counts


def kernels() -> dict[str, object]:
    """The modules to compile, by a short name."""
    from warpscrew.kernels import fibre_parallel as kp
    from warpscrew.kernels.particle_pairs import make_pair_kernel

    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    bed = sb.build_scene(bedmod.make_bed(1000)).with_overrides(
        {"settings.pair_list": "full", "settings.neighbour_layout": "slot_major"}
    )
    sim = ws.Simulation(bed, device="cpu", threads=1)
    s = bed.settings

    def pair(uniform: bool, cap: int | None):
        return make_pair_kernel(
            s.tangential_model,
            s.rolling_model != "none",
            False,
            precision=s.precision,
            uniform=uniform,
            cuda_max_registers=cap,
        )

    out: dict[str, object] = {"bed walls": sim._k_force}
    for cap in (None, 64, 96):
        tag = f" cap {cap}" if cap else ""
        out[f"bed pairs (full, uniform){tag}"] = pair(True, cap)
        out[f"bed walls + pairs fused{tag}"] = sim.wall_pair_kernel(cuda_max_registers=cap)
    out["bed pairs (full, general)"] = pair(False, None)
    out["screw fibre bonds (per_node)"] = kp.fibre_bond_kernel
    out["screw fibre nodes (per_node)"] = kp.node_kernel(True)
    out["screw fibre advance (per_block)"] = kp.block_kernel(True)
    out["screw fibre advance (per_warp)"] = kp.warp_kernel(True)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--arch", type=int, default=90, help="CUDA architecture (90: H100/H200)")
    p.add_argument("--no-write", action="store_true")
    a = p.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, kernel) in enumerate(kernels().items()):
            folder = Path(tmp) / str(k)
            files = wp.compile_aot_module(
                kernel.module, arch=a.arch, module_dir=str(folder), use_ptx=False
            )
            counts = register_counts(next(f for f in files if f.suffix == ".cubin"))
            forward = [v for sym, v in counts.items() if sym.endswith("_cuda_kernel_forward")]
            rows.append((name, max(forward)))
    print(f"{'kernel (sm_' + str(a.arch) + ')':44s} {'registers':>9s} {'warps/SM':>8s}")
    table = {}
    for name, registers in rows:
        # register-limited residency: 65 536 registers per SM, allocated per warp in
        # threads x registers rounded up to 8 per thread; at most 64 warps per SM (sm_90)
        warps = min(64, 65536 // (32 * 8 * ((max(registers, 1) + 7) // 8)))
        table[name] = {"registers": registers, "resident_warps_per_sm": warps}
        print(f"{name:44s} {registers:9d} {warps:8d}")
    if not a.no_write:  # a static figure: no throughput, the record's speed fields stay empty
        write_result(
            BENCH,
            {"code": "warpscrew", "device": f"sm_{a.arch} (compiled, not run)",
             "n_spheres": 0, "dt_s": None, "steps": 0, "sphere_steps_per_s": None,
             "kernels": table},
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
