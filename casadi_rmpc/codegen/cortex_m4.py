"""The export on a Cortex-M4F: the declared part, the bare-metal runner, sizes, and the run.

An exported folder carries a bare-metal runner (``m4/``: start-up code, a linker script with the
part's flash and RAM, the instruction clock) beside its example; ``make m4-run`` (float, the
part's precision) and ``make m4-run-double`` build the example with ``arm-none-eabi-gcc`` and
newlib's semihosting library and run it on QEMU's ``mps2-an386`` board (a Cortex-M4F), which
replays the recorded states and compares statuses and inputs with the host's.

Instructions per step: QEMU runs with ``-icount shift=5`` (a fixed 32 ns of virtual time per
instruction), so the SysTick, clocked by the virtual processor clock, counts instructions; the
runner calibrates ticks to instructions on a loop of known length (1.25 instructions per tick).
The estimate in µs on a part is instructions / MHz, i.e. one instruction per cycle: most of the
M4's integer and single-precision FPU instructions issue in one cycle, while loads after flash
wait states, branches (1-3 cycles), divisions and double-precision arithmetic (library calls,
counted as their instructions) make the real figure higher, typically by 1.2-1.5x.

``cortex_m4_sizes`` measures the controller's own objects (``SOURCES``, not the example): flash =
text + rodata + data, RAM = data + bss; the link of the runner says whether everything, the
example's recorded data and newlib's printf included, fits the part.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from .._process import run as run_process
from ..errors import BackendError, CodegenUnsupportedError, InvalidArgumentError
from ._templates import render

__all__ = ["Part", "PARTS", "DEFAULT_PART", "part_of", "runner_files", "toolchain", "cortex_m4_sizes", "emulate",
           "cortex_m4_report", "M4_CFLAGS", "QEMU_SHIFT"]

#: the compile flags of every M4 build (sizes and runs alike): hard float on the FPv4-SP
M4_CFLAGS = ("-std=c99", "-O2", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
             "-ffunction-sections", "-fdata-sections")
#: QEMU's -icount shift of the Makefile's M4_RUN (2^5 ns of virtual time per instruction)
QEMU_SHIFT = 5


@dataclass(frozen=True)
class Part:
    """A microcontroller the export targets: its flash and (contiguous) RAM in KiB, whether it has
    the single-precision FPU, the stack the runner reserves, and the clock for the µs estimate."""

    name: str
    flash_kib: int
    ram_kib: int
    fpu: bool = True
    stack_kib: int = 8  # the exports' frames sum to 3 KB at most (stack_bound_bytes); printf's own beside
    mhz: float = 168.0

    def __post_init__(self):
        for field in ("flash_kib", "ram_kib", "stack_kib"):
            v = getattr(self, field)
            if isinstance(v, bool) or int(v) != v or v <= 0:
                raise InvalidArgumentError(f"Part.{field} must be a positive integer (KiB); got {v!r}")
        if self.stack_kib >= self.ram_kib:
            raise InvalidArgumentError(f"Part {self.name}: a {self.stack_kib} KiB stack leaves no RAM of {self.ram_kib} KiB")
        if not self.mhz > 0:
            raise InvalidArgumentError(f"Part.mhz must be positive; got {self.mhz!r}")


#: parts by name; the default is the issue's class of part: 512 KiB flash, 128 KiB RAM, 168 MHz
PARTS = {p.name: p for p in (
    Part("cortex-m4f-512k-128k", 512, 128),
    Part("stm32f405rg", 1024, 128),  # its 64 KiB CCM is a separate region: the runner links one contiguous RAM
    Part("stm32f411re", 512, 128, mhz=100.0),
    Part("stm32f303re", 512, 64, mhz=72.0),
    Part("stm32f103rb", 128, 20, fpu=False, mhz=72.0),  # a Cortex-M3: no FPU
)}
DEFAULT_PART = "cortex-m4f-512k-128k"


def part_of(part) -> Part:
    """A ``Part`` from a name of ``PARTS`` or a Part; a part without the FPU is refused."""
    if isinstance(part, str):
        if part not in PARTS:
            raise InvalidArgumentError(f"part {part!r} unknown; known: {sorted(PARTS)} (or pass a codegen.Part)")
        part = PARTS[part]
    if not isinstance(part, Part):
        raise InvalidArgumentError(f"part must be a name of codegen.PARTS or a codegen.Part; got {type(part).__name__}")
    if not part.fpu:
        raise CodegenUnsupportedError(
            f"{part.name} has no FPU: every float operation of the QP would be emulated in software; the export "
            "targets Cortex-M4F parts (fpv4-sp-d16): choose one with an FPU")
    return part


#: the declared part in an exported folder
PART_FILE = "m4/part.json"
#: QEMU's mps2-an386: 4 MiB of SSRAM at 0 (its "flash") and 4 MiB at 0x20000000
BOARD = Part("mps2-an386", 4096, 4096)


def runner_files(part: Part) -> dict:
    """The folder's ``m4/`` files for ``part``: start-up, instruction clock, the part's linker
    script, the board's (``link_board.ld``, for a controller too large for the part), and the
    part itself (``part.json``, which ``cortex_m4_report`` reads back)."""
    def link(p):
        return render("m4_link.in.ld", flash_kib=str(p.flash_kib), ram_kib=str(p.ram_kib), stack_kib=str(p.stack_kib))

    return {"m4/startup.c": render("m4_startup.c"), "m4/m4_clock.h": render("m4_clock.h"), "m4/link.ld": link(part),
            "m4/link_board.ld": link(BOARD), PART_FILE: json.dumps(asdict(part), indent=1) + "\n"}


def toolchain() -> str | None:
    """None when the M4 tools are here; else what is missing and where it comes from."""
    missing = [t for t in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm") if shutil.which(t) is None]
    if not missing:
        spec = subprocess.run(["arm-none-eabi-gcc", "-print-file-name=rdimon.specs"], capture_output=True, text=True)
        if not Path(spec.stdout.strip()).is_file():
            missing.append("newlib's rdimon.specs")
    if missing:
        return (f"missing {', '.join(missing)}: Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi and "
                "qemu-system-arm provide them")
    return None


def _require_tools() -> None:
    why = toolchain()
    if why is not None:
        raise BackendError(f"the Cortex-M4 tools are not installed ({why})")


def _sources(folder: Path) -> list:
    line = next(ln for ln in (folder / "Makefile").read_text().splitlines() if ln.startswith("SOURCES ="))
    return line.split("=", 1)[1].split()


def _object_sizes(objs, cwd) -> dict:
    res = run_process(["arm-none-eabi-size", "-A", *objs], cwd=cwd, capture_output=True, text=True)
    sec = {"text": 0, "rodata": 0, "data": 0, "bss": 0}
    for line in res.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[1].isdigit():
            name, n = parts[0], int(parts[1])
            for key in sec:
                if name.startswith("." + key) or (key == "bss" and name == "COMMON"):
                    sec[key] += n
    return sec


def cortex_m4_sizes(folder) -> dict | None:
    """The controller's objects (every file of ``SOURCES``, DAQP's included) built for a Cortex-M4F
    with ``arm-none-eabi-gcc`` at the runner's flags, in double and single precision: flash = text +
    rodata + data, RAM = data + bss (the static work arrays and DAQP's arena). The stack apart:
    the largest frame and ``stack_bound_bytes``, the sum of every frame (a bound on any call
    chain when all frames are static and nothing recurses, as in DAQP and the generated C). None
    when the tools are missing (``toolchain()`` says which)."""
    if toolchain() is not None:
        return None
    folder = Path(folder).resolve()
    out = {"compiler": "arm-none-eabi-gcc " + " ".join(M4_CFLAGS)}
    for precision, defines in (("double", []), ("single", [f"-D{folder.name.upper()}_SINGLE_PRECISION"])):
        with tempfile.TemporaryDirectory() as tmp:
            objs, frames, dynamic = [], [], False
            for src in _sources(folder):
                obj = Path(tmp) / (src.replace("/", "_")[:-2] + ".o")
                res = run_process(["arm-none-eabi-gcc", *M4_CFLAGS, *defines, "-fstack-usage", "-c", str(folder / src),
                                   "-o", str(obj)], cwd=tmp, capture_output=True, text=True)
                if res.returncode != 0:
                    raise BackendError(f"cross-compiling {src} for Cortex-M4 ({precision}) failed:\n{res.stderr[-2000:]}")
                objs.append(str(obj))
                su = obj.with_suffix(".su")
                for line in su.read_text().splitlines() if su.exists() else []:
                    cols = line.split("\t")
                    if len(cols) == 3 and cols[1].isdigit():
                        frames.append(int(cols[1]))
                        dynamic = dynamic or cols[2] != "static"
            sec = _object_sizes(objs, tmp)
        out[precision] = {"flash_bytes": sec["text"] + sec["rodata"] + sec["data"], "ram_bytes": sec["data"] + sec["bss"],
                          "sections": sec, "stack_frame_max_bytes": max(frames, default=None),
                          "stack_bound_bytes": None if dynamic or not frames else sum(frames)}
    out.update(flash_bytes=out["double"]["flash_bytes"], ram_bytes=out["double"]["ram_bytes"], precision="double",
               float={"flash_bytes": out["single"]["flash_bytes"], "ram_bytes": out["single"]["ram_bytes"]})
    return out


_OVERFLOW = re.compile(r"region `(\w+)' overflowed by (\d+) bytes")


def emulate(folder, precision: str = "single", timeout_s: float = 1800.0) -> dict:
    """Build the folder's runner (``make example_m4.elf``, or ``example_m4_double.elf``) in a clean
    copy and run it on QEMU: the example's JSON (cases, status_mismatches, max_rel_diff,
    instructions_per_step: {median, p99, max}, ..., and the stack's high-water mark,
    stack_used_bytes) with its exit code, the runner's own sizes and ``fits_part``. A runner that
    does not fit the part does not link: then ``fits_part`` is False, ``overflow_bytes`` says by
    how much each region overflowed, and the run is on the board's memory instead
    (``linked_for``), so its statuses and instructions are still known."""
    if precision not in ("single", "double"):
        raise InvalidArgumentError(f"precision must be 'single' or 'double'; got {precision!r}")
    _require_tools()
    folder = Path(folder).resolve()
    elf = "example_m4.elf" if precision == "single" else "example_m4_double.elf"
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / folder.name
        shutil.copytree(folder, work)
        link, over = [], None
        res = run_process(["make", "-s", elf], cwd=work, capture_output=True, text=True)
        if res.returncode != 0:
            over = {m.group(1): int(m.group(2)) for m in _OVERFLOW.finditer(res.stderr)}
            if not over:
                raise BackendError(f"the Cortex-M4 runner of {folder.name} did not build ({precision}):\n"
                                   f"{res.stderr[-3000:]}")
            link = ["M4_LINK=m4/link_board.ld"]  # too large for the part: run it on the board's memory
            res = run_process(["make", "-s", elf, *link], cwd=work, capture_output=True, text=True)
            if res.returncode != 0:
                raise BackendError(f"the Cortex-M4 runner of {folder.name} does not fit even the board "
                                   f"({precision}):\n{res.stderr[-3000:]}")
        sec = _object_sizes([elf], work)
        try:
            run = run_process(["make", "-s", "m4-run" if precision == "single" else "m4-run-double", *link], cwd=work,
                              capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise BackendError(f"the emulated {folder.name} ({precision}) did not finish in {timeout_s:.0f} s") from None
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise BackendError(f"the emulated {folder.name} ({precision}) printed no result (exit {run.returncode}):\n"
                           f"{run.stdout[-2000:]}{run.stderr[-2000:]}")
    result = {}
    for line in lines:  # the example's line, then the runner's stack high-water mark
        result.update(json.loads(line))
    result.update(exit_code=run.returncode, fits_part=over is None, overflow_bytes=over,
                  linked_for="part" if over is None else BOARD.name,
                  runner={"flash_bytes": sec["text"] + sec["rodata"] + sec["data"], "ram_bytes": sec["data"] + sec["bss"]})
    return result


def cortex_m4_report(folder, precisions=("single", "double")) -> dict | None:
    """The ``cortex_m4`` entry of export.json: the controller's sizes (double, and ``float``), the
    part (the folder's ``m4/part.json``), and per precision the emulated run's cases, status
    mismatches, largest relative input difference and instructions per step, with the estimate
    in µs at the part's clock. None when the tools are missing."""
    sizes = cortex_m4_sizes(folder)
    if sizes is None:
        return None
    part = Part(**json.loads((Path(folder) / PART_FILE).read_text()))
    emulated = {}
    for precision in precisions:
        r = emulate(folder, precision)
        ips = r["instructions_per_step"]
        r["estimated_us_at_part_clock"] = {k: ips[k] / part.mhz for k in ("median", "max")}
        r["stack_within_reserve"] = r.get("stack_used_bytes", 0) <= part.stack_kib * 1024
        emulated[precision] = r
    out = {**sizes, "part": asdict(part), "emulated": {"precision": emulated},
           "estimate": f"µs = instructions / {part.mhz:g} MHz (one instruction per cycle; see codegen.cortex_m4)"}
    return out
