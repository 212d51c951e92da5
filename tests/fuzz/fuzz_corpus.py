"""The hostile-input corpus of tests/fuzz/test_fuzz_cli.py, and the harness that runs a case.

A **case** is a scene file (or none: a packaged scene) and a ``warpscrew run`` command line.
The corpus is generated, deterministically, from:

* **mutations of every packaged scene** (``warpscrew/scenes/*.usda``): each authored attribute
  line is rewritten, one at a time, by its type: numbers (``double``, ``float``) to NaN, +-inf,
  0, -1, 1e300, -1e300, 1e-300 and a string; integers to 0, -1, 2^31 - 1, 10^9, 10^20, 2.5 and
  NaN; booleans to NaN, 1e300, 2 and a string; vectors to a NaN, an inf, zero and 1e300
  components; arrays to a NaN element, empty and 1e300; tokens and strings to an unknown
  token, an empty one, a path (``../../escape``, ``/tmp/abs``) and control characters;
  relationships to a dangling target; and the attribute's type name swapped;
* **crafted files**: .usdc crates with a lying header (TOC beyond the file, a huge section
  count, a section beyond the file, TOKENS / STRINGS / FIELDS claiming 2^30 entries, a
  truncated crate), .usda files (empty, garbage, no default prim, sublayers and references
  leaving the folder, 20,000 coincident spheres, a 2 km fill box, dt = 1e-300, a 1e300 s
  duration, a probe cadence longer than the run, a scene name that is a path);
* **command lines**: bad numbers (``--duration nan|inf|-1|0|1e300``, ``--threads 0``,
  ``--max-memory junk``), bad output paths (``--record .``, a missing folder, a checkpoint
  in a folder that is a file, ``--output-dir`` missing) and ``--set`` overrides past physical
  sense (a 1 km screw, dt 1e-300, NaN booleans).

Every case runs ``warpscrew run ... --check`` (validate, budget, print the plan; no Warp, no
kernels, nothing stepped) in its own empty working folder, in a subprocess under
``MEMORY_LIMIT`` (RLIMIT_AS) and ``TIME_LIMIT``, with HOME and TMPDIR pointed at empty folders
of its own. The outcome must be one of the two **classes**:

* ``ok``: exit 0, no ``warpscrew: error:`` line (a valid scene, e.g. a renamed material, a
  display-only attribute, a path-like scene name: names never choose where files go);
* ``refused``: exit 2, exactly one non-blank stderr line, starting ``warpscrew: error:`` and
  naming a key and its value (``KEY = VALUE``).

In both: no traceback, nothing left in the working folder, HOME or TMPDIR, the input
folder unchanged, and in ``WARPSCREW_CACHE_DIR`` (a folder of the case's own) nothing but the
user's cache of calibrated damping ratios (warpscrew/contact.py). Some cases also carry an
``expect`` (the class they must have) and ``words`` (what the refusal must name).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import os
import re
import resource
import struct
import subprocess
import sys
from pathlib import Path

#: address-space limit of a case's process [bytes] (python + numpy + usd-core map ~0.6 GiB)
MEMORY_LIMIT = 3 * 2**30
#: wall-clock limit of a case [s] (a refused case takes ~0.5 s, a checked screw ~3 s alone)
TIME_LIMIT = 90
#: the memory budget every case runs under (deterministic outcomes whatever the host's free
#: memory): --max-memory
MAX_MEMORY = "1GiB"


@dataclasses.dataclass
class Case:
    id: str
    files: dict[str, bytes]  # written to the case's input folder
    scene: str  # a packaged name or a file name in ``files``
    args: list[str]
    expect: str | None = None  # "ok" | "refused" | None (either class)
    words: tuple[str, ...] = ()  # the refusal names these
    kind: str = "mutation"


# --------------------------------------------------------------------------------------------
# mutations of the packaged scenes
# --------------------------------------------------------------------------------------------
_ATTR = re.compile(
    r"^(?P<indent>[ \t]*)(?P<pre>(?:custom[ \t]+)?(?:uniform[ \t]+)?)"
    r"(?P<type>[A-Za-z0-9]+(?:\[\])?)[ \t]+(?P<name>[\w:]+)[ \t]*=[ \t]*(?P<value>.+?)[ \t]*$",
    re.MULTILINE,
)
_NUMBER_VALUES = ["nan", "inf", "-inf", "0", "-1", "1e300", "-1e300", "1e-300", '"x"']
_INT_VALUES = ["0", "-1", "2147483647", "1000000000", "100000000000000000000", "2.5", "nan"]
_BOOL_VALUES = ["nan", "1e300", "2", '"yes"']
_VEC_VALUES = ["(nan, 0, 0)", "(0, inf, 0)", "(0, 0, 0)", "(1e300, 1e300, 1e300)", "(1, 2)"]
_ARRAY_VALUES = {
    "double[]": ["[nan]", "[]", "[1e300]"],
    "float[]": ["[nan]", "[]", "[1e300]"],
    "point3d[]": ["[(nan, 0, 0)]", "[]", "[(1e300, 0, 0)]"],
    "point3f[]": ["[(nan, 0, 0)]", "[]"],
    "vector3d[]": ["[(nan, 0, 0)]", "[(1e300, 0, 0)]"],
    "vector3f[]": ["[(inf, 0, 0)]"],
}
_TEXT_VALUES = ['"no_such_value"', '""', '"../../escape/x"', '"/tmp/abs/x"', '"a\\x01b\\tc"']
_REL_VALUES = ["</World/NoSuchPrim>", "</World>"]
_RETYPE = {"double": "string", "int": "double", "bool": "int", "token": "double", "string": "int"}


def packaged_scenes() -> dict[str, str]:
    """{name: text} of every packaged scene."""
    root = importlib.resources.files("warpscrew.scenes")
    out = {}
    for item in sorted(root.iterdir(), key=lambda x: x.name):
        if item.name.endswith(".usda"):
            out[item.name[: -len(".usda")]] = item.read_text()
    return out


def _values_for(usd_type: str, name: str) -> list[str]:
    base = usd_type.removesuffix("[]")
    if usd_type in _ARRAY_VALUES:
        return _ARRAY_VALUES[usd_type]
    if usd_type.endswith("[]"):
        return ["[]"]
    if base in ("double", "float", "half"):
        return _NUMBER_VALUES
    if base in ("int", "int64", "uint"):
        values = list(_INT_VALUES)
        if any(k in name.lower() for k in ("count", "segments", "starts", "bins", "capacity")):
            values.append("4000000000")  # a huge count (int64)
        return values
    if base == "bool":
        return _BOOL_VALUES
    if base in ("point3d", "vector3d", "double3", "float3", "vector3f", "point3f", "color3f"):
        return _VEC_VALUES
    if base in ("quatd", "quatf"):
        return ["(nan, 0, 0, 1)", "(0, 0, 0, 0)"]
    if base in ("token", "string"):
        return _TEXT_VALUES
    return ['"x"']


def mutation_cases() -> list[Case]:
    cases = []
    for scene, text in packaged_scenes().items():
        for k, m in enumerate(_ATTR.finditer(text)):
            usd_type, name = m.group("type"), m.group("name")
            if usd_type == "rel":
                values = _REL_VALUES
            else:
                values = _values_for(usd_type, name)
            head = text[: m.start("value")]
            tail = text[m.end("value") :]
            short = name.split(":")[-1]
            for j, v in enumerate(values):
                mutated = head + v + tail
                cases.append(
                    Case(
                        f"{scene}-{k:03d}-{short}-{j}",
                        {f"{scene}.usda": mutated.encode("utf-8", "surrogateescape")},
                        f"{scene}.usda",
                        [],
                    )
                )
            new_type = _RETYPE.get(usd_type)
            if new_type is not None:
                mutated = text[: m.start("type")] + new_type + text[m.end("type") :]
                cases.append(
                    Case(
                        f"{scene}-{k:03d}-{short}-type",
                        {f"{scene}.usda": mutated.encode()},
                        f"{scene}.usda",
                        [],
                    )
                )
    return cases


# --------------------------------------------------------------------------------------------
# crafted files
# --------------------------------------------------------------------------------------------
def _crate_sections(data: bytes) -> dict[str, tuple[int, int, int]]:
    """{name: (toc entry offset, start, size)} of a crate."""
    (toc,) = struct.unpack_from("<q", data, 16)
    (n,) = struct.unpack_from("<Q", data, toc)
    out = {}
    for k in range(n):
        at = toc + 8 + 32 * k
        name, start, size = struct.unpack_from("<16sqq", data, at)
        out[name.rstrip(b"\0").decode()] = (at, start, size)
    return out


def crate_cases(crate: bytes, stem: str) -> list[Case]:
    """Lying headers of one valid crate (``crate``: its bytes)."""
    sec = _crate_sections(crate)
    (toc,) = struct.unpack_from("<q", crate, 16)
    cases: list[tuple[str, bytes, tuple[str, ...]]] = [("valid", crate, ())]

    def patched(offset: int, fmt: str, value: int) -> bytes:
        b = bytearray(crate)
        struct.pack_into(fmt, b, offset, value)
        return bytes(b)

    cases.append(("toc-beyond", patched(16, "<q", len(crate) + 4096), ("tocOffset",)))
    cases.append(("toc-negative", patched(16, "<q", -8), ("tocOffset",)))
    cases.append(("sections-huge", patched(toc, "<Q", 2**40), ("numSections",)))
    at, start, size = sec["TOKENS"]
    cases.append(("tokens-size-beyond", patched(at + 24, "<q", 2**30), ("TOKENS", "start/size")))
    cases.append(("tokens-count", patched(start, "<Q", 2**30), ("TOKENS", "numTokens")))
    cases.append(("tokens-raw", patched(start + 8, "<Q", 2**40), ("TOKENS", "uncompressedSize")))
    cases.append(("tokens-packed", patched(start + 16, "<Q", 2**40), ("TOKENS", "compressedSize")))
    at, start, size = sec["STRINGS"]
    cases.append(("strings-count", patched(start, "<Q", 2**30), ("STRINGS", "count")))
    for name in ("FIELDS", "FIELDSETS", "PATHS", "SPECS"):
        at, start, size = sec[name]
        cases.append((f"{name.lower()}-count", patched(start, "<Q", 2**50), (name, "count")))
    a_at, a_start, _a = sec["TOKENS"]
    b_at, b_start, _b = sec["STRINGS"]
    cases.append(("overlap", patched(b_at + 16, "<q", a_start), ("start",)))
    cases.append(("truncated", crate[: len(crate) // 2], ("tocOffset",)))
    cases.append(("magic-only", crate[:8], ("bootstrap",)))
    return [
        Case(
            f"crate-{stem}-{cid}",
            {f"{stem}.usdc": data},
            f"{stem}.usdc",
            [],
            expect="ok" if cid == "valid" else "refused",
            words=words,
            kind="crafted",
        )
        for cid, data, words in cases
    ]


def _usda(body: str, name: str = "crafted", physics: str = "") -> str:
    return (
        '#usda 1.0\n(\n    defaultPrim = "World"\n    metersPerUnit = 1\n    kilogramsPerUnit = 1\n'
        '    upAxis = "Z"\n)\n\ndef Xform "World"\n{\n'
        f'    custom string warpscrew:name = "{name}"\n'
        '    def PhysicsScene "PhysicsScene"\n    {\n'
        "        custom vector3d warpscrew:gravity = (0, 0, -9.81)\n"
        f"{physics}"
        "    }\n"
        '    def Scope "Materials"\n    {\n'
        '        def Material "m" (\n            prepend apiSchemas = ["PhysicsMaterialAPI"]\n'
        "        )\n        {\n            float physics:density = 1000\n"
        "            custom double warpscrew:density = 1000\n"
        "            custom double warpscrew:youngsModulus = 10000000\n"
        "            custom double warpscrew:poissonRatio = 0.3\n"
        '            custom string warpscrew:name = "m"\n        }\n    }\n'
        '    def Scope "Interactions"\n    {\n        def Scope "m__m"\n        {\n'
        "            custom rel warpscrew:materialA = </World/Materials/m>\n"
        "            custom rel warpscrew:materialB = </World/Materials/m>\n"
        "            custom double warpscrew:restitution = 0.5\n"
        "            custom double warpscrew:friction = 0.5\n"
        "            custom double warpscrew:rollingFriction = 0\n        }\n    }\n"
        f"{body}"
        "}\n"
    )


def _spheres(points: str, radii: str) -> str:
    return (
        '    def Scope "Spheres"\n    {\n'
        '        def Points "block0" (\n            prepend apiSchemas = ["MaterialBindingAPI"]\n'
        "        )\n        {\n            rel material:binding:physics = </World/Materials/m>\n"
        f"            custom point3d[] warpscrew:positions = [{points}]\n"
        f"            custom double[] warpscrew:radii = [{radii}]\n        }}\n    }}\n"
    )


def _fill(lo: str, hi: str, count: int, radius: float) -> str:
    return (
        '    def Scope "Fills"\n    {\n        def Scope "fill0"\n        {\n'
        f"            custom int warpscrew:count = {count}\n"
        f"            custom double warpscrew:radius = {radius}\n"
        f"            custom point3d warpscrew:boxLo = {lo}\n"
        f"            custom point3d warpscrew:boxHi = {hi}\n"
        "            custom rel warpscrew:material = </World/Materials/m>\n        }\n    }\n"
    )


def usda_cases() -> list[Case]:
    one = _spheres("(0, 0, 0.01)", "0.001")
    coincident = _spheres(
        ", ".join(["(0.005, 0.005, 0.005)"] * 20000), ", ".join(["0.001"] * 20000)
    )
    small_fill = _fill("(0, 0, 0)", "(0.02, 0.02, 0.02)", 20, 0.001)
    specs: list[tuple[str, str, str | None, tuple[str, ...], list[str]]] = [
        ("valid", _usda(one), "ok", (), []),
        ("valid-fill", _usda(small_fill), "ok", (), []),
        ("empty", "", "refused", (), []),
        ("garbage", "this is { not ( usd", "refused", (), []),
        ("header-only", "#usda 1.0\n", "refused", ("stage",), []),
        (
            "no-default-prim",
            _usda(one).replace('    defaultPrim = "World"\n', ""),
            "refused",
            ("defaultPrim",),
            [],
        ),
        (
            "sublayer-outside",
            _usda(one).replace("(\n", "(\n    subLayers = [@../../outside.usda@]\n", 1),
            "refused",
            ("outside.usda",),
            [],
        ),
        (
            "reference-abs",
            _usda(one).replace(
                'def Xform "World"\n', 'def Xform "World" (\n    references = @/etc/passwd@\n)\n', 1
            ),
            "refused",
            ("/etc/passwd",),
            [],
        ),
        ("coincident-20000", _usda(coincident), "refused", ("spheres", "position"), []),
        (
            "fill-2km",
            _usda(_fill("(0, 0, 0)", "(2000, 2000, 2000)", 10, 0.001)),
            "refused",
            ("box_hi", "budget"),
            [],
        ),
        (
            "fill-count-huge",
            _usda(_fill("(0, 0, 0)", "(0.02, 0.02, 0.02)", 2**40, 0.001)),
            "refused",
            ("count",),
            [],
        ),
        (
            "dt-1e-300",
            _usda(one, physics="        custom double warpscrew:timeStep:dt = 1e-300\n"),
            "refused",
            ("dt", "1e-300"),
            [],
        ),
        (
            "duration-1e300",
            _usda(one, physics="        custom double warpscrew:duration = 1e300\n"),
            "refused",
            ("duration",),
            [],
        ),
        (
            "duration-nan",
            _usda(one, physics="        custom double warpscrew:duration = nan\n"),
            "refused",
            ("duration", "nan"),
            [],
        ),
        (
            "bool-nan",
            _usda(one, physics="        custom bool warpscrew:settings:cudaGraphs = nan\n"),
            "refused",
            ("cudaGraphs", "nan"),
            [],
        ),
        (
            "bool-1e300",
            _usda(
                one, physics="        custom bool warpscrew:settings:fibreFibreContact = 1e300\n"
            ),
            "refused",
            ("fibreFibreContact", "1e300"),
            [],
        ),
        (
            "int-fraction",
            _usda(one, physics="        custom int warpscrew:settings:contactsPerParticle = 2.5\n"),
            "refused",
            ("contactsPerParticle", "2.5"),
            [],
        ),
        (
            "contacts-huge",
            _usda(
                small_fill,
                physics="        custom int warpscrew:settings:contactsPerParticle = 2000000000\n",
            ),
            "refused",
            ("contacts_per_particle",),
            [],
        ),
        (
            "cadence-long",
            _usda(one, physics="        custom double warpscrew:output:everyTime = 100\n"),
            "ok",
            (),
            [],
        ),
        ("name-abs-path", _usda(one, name="/tmp/warpscrew-fuzz-escape/x"), "ok", (), []),
        ("name-dotdot", _usda(one, name="../../../x"), "ok", (), []),
        ("name-control", _usda(one, name="a\\x01\\nb"), "ok", (), []),
        (
            "dangling-binding",
            _usda(one.replace("</World/Materials/m>", "</World/Materials/nope>")),
            "refused",
            ("material:binding:physics",),
            [],
        ),
    ]
    return [
        Case(
            f"usda-{cid}",
            {"scene.usda": text.encode("utf-8", "surrogateescape")},
            "scene.usda",
            args,
            expect,
            words,
            "crafted",
        )
        for cid, text, expect, words, args in specs
    ]


def cli_cases() -> list[Case]:
    specs: list[tuple[str, list[str], str, tuple[str, ...]]] = [
        ("duration-nan", ["--duration", "nan"], "refused", ("--duration", "nan")),
        ("duration-inf", ["--duration", "inf"], "refused", ("--duration", "inf")),
        ("duration-neg", ["--duration", "-1"], "refused", ("--duration", "-1")),
        ("duration-zero", ["--duration", "0"], "refused", ("--duration", "0")),
        ("duration-word", ["--duration", "long"], "refused", ("--duration", "long")),
        ("duration-1e300", ["--duration", "1e300"], "refused", ("duration",)),
        ("duration-1e3", ["--duration", "1e3"], "refused", ("duration", "--allow-long")),
        ("duration-1e3-allowed", ["--duration", "1e3", "--allow-long"], "ok", ()),
        ("checkpoint-every-nan", ["--checkpoint-every", "nan"], "refused", ("--checkpoint-every",)),
        ("threads-zero", ["--threads", "0"], "refused", ("--threads", "0")),
        ("max-memory-junk", ["--max-memory", "lots"], "refused", ("--max-memory", "lots")),
        ("max-memory-tiny", ["--max-memory", "1k"], "refused", ("budget",)),
        ("record-dot", ["--record", "."], "refused", ("--record", "folder")),
        (
            "record-missing",
            ["--record", "missing/sub/out.rrd"],
            "refused",
            ("--record", "does not exist"),
        ),
        ("record-suffix", ["--record", "out.txt"], "refused", ("--record", ".rrd")),
        ("usd-dot", ["--usd", "."], "refused", ("--usd",)),
        (
            "checkpoint-in-file",
            ["--checkpoint", "in/file.txt/x.ckpt"],
            "refused",
            ("--checkpoint",),
        ),
        ("output-dir-missing", ["--output-dir", "nowhere"], "refused", ("--output-dir", "nowhere")),
        ("set-screw-1km", ["--set", "screw.length=1000"], "refused", ("screw", "length")),
        ("set-dt-1e-300", ["--set", "time_step.dt=1e-300"], "refused", ("dt", "1e-300")),
        ("set-bool-nan", ["--set", "settings.cuda_graphs=nan"], "refused", ("cuda_graphs", "nan")),
        (
            "set-bool-1e300",
            ["--set", "settings.fibre_fibre_contact=1e300"],
            "refused",
            ("fibre_fibre_contact",),
        ),
        ("set-name-path", ["--set", "name=/tmp/warpscrew-fuzz-escape/x"], "ok", ()),
        ("set-syntax", ["--set", "screw.rpm"], "refused", ("KEY=VALUE",)),
        ("set-unknown", ["--set", "screw.colour=red"], "refused", ("colour",)),
        ("cadence-long", ["--duration", "1e-4"], "ok", ()),
        ("valid", [], "ok", ()),
    ]
    return [
        Case(
            f"cli-{cid}",
            {"file.txt": b"a file, not a folder"} if "file.txt" in " ".join(args) else {},
            "flexible_screw",
            args,
            expect,
            words,
            "cli",
        )
        for cid, args, expect, words in specs
    ]


def crafted_cases(tmp: Path) -> list[Case]:
    """The crafted .usdc (made from every packaged scene, saved as a crate), .usda and CLI
    cases; ``tmp``: a folder to write the crates in."""
    import warpscrew as ws

    out: list[Case] = []
    for name in packaged_scenes():
        path = tmp / f"{name}.usdc"
        ws.load_scene(name).save(str(path))
        out += crate_cases(path.read_bytes(), name)
    return out + usda_cases() + cli_cases()


# --------------------------------------------------------------------------------------------
# the harness
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Outcome:
    case: Case
    returncode: int
    stdout: str
    stderr: str
    seconds: float
    problems: list[str]

    @property
    def cls(self) -> str:
        return {0: "ok", 2: "refused"}.get(self.returncode, f"exit {self.returncode}")


def _limits() -> None:  # runs in the child before exec
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


#: a refusal names a key and its value: "...: KEY = VALUE..." (or "--option = VALUE")
_NAMES_KEY_VALUE = re.compile(r"(?:^|: )[\w\-./:<>\[\]' ]*?[\w\]>'] = \S")


def run_case(case: Case, root: Path, *, check: bool = True) -> Outcome:
    """Run one case in ``root/<case.id>`` (see the module docstring) and judge it."""
    import time

    base = root / case.id
    inputs, work, home, tmp, cache = (base / d for d in ("in", "work", "home", "tmp", "cache"))
    for d in (inputs, work, home, tmp, cache):
        d.mkdir(parents=True)
    for name, data in case.files.items():
        (inputs / name).write_bytes(data)
    before = {n: (inputs / n).read_bytes() for n in case.files}
    scene = str(inputs / case.scene) if case.scene in case.files else case.scene
    # the in/ paths in args are relative to the case folder
    args = [a.replace("in/", str(inputs) + "/") for a in case.args]
    argv = [sys.executable, "-m", "warpscrew.cli", "run", scene, "--quiet", *args]
    if check:
        argv.append("--check")
    if not any(a == "--max-memory" for a in args):
        argv += ["--max-memory", MAX_MEMORY]
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "HOME": str(home),
        "TMPDIR": str(tmp),
        "PYTHONDONTWRITEBYTECODE": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "WARPSCREW_THREADS": "1",
        # the user's cache of calibrated damping ratios (warpscrew/contact.py): the one file
        # a check may write, in the folder the user's environment names
        "WARPSCREW_CACHE_DIR": str(cache),
        "LANG": "C.UTF-8",
    }
    if "VIRTUAL_ENV" in os.environ:
        env["VIRTUAL_ENV"] = os.environ["VIRTUAL_ENV"]
    t0 = time.perf_counter()
    problems: list[str] = []
    try:
        proc = subprocess.run(
            argv,
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            errors="replace",
            timeout=TIME_LIMIT,
            preexec_fn=_limits,
        )
        rc, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc, out, err = -1, str(exc.stdout or ""), str(exc.stderr or "")
        problems.append(f"ran past the time limit {TIME_LIMIT} s")
    seconds = time.perf_counter() - t0
    # judge
    if "Traceback" in out or "Traceback" in err:
        problems.append("a traceback")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("warpscrew: error:")]
    if rc == 2:
        if len(lines) != 1 or len(errors) != 1:
            problems.append(
                f"a refusal of {len(lines)} stderr line(s), {len(errors)} error line(s)"
            )
        elif not _NAMES_KEY_VALUE.search(errors[0][len("warpscrew: error:") :]):
            problems.append("a refusal that names no KEY = VALUE")
        for w in case.words:
            if errors and w not in errors[0]:
                problems.append(f"a refusal that does not name {w!r}")
    elif rc == 0:
        if errors:
            problems.append("exit 0 with an error line")
    elif rc != -1:
        problems.append(f"exit status {rc} (neither 0 nor 2)")
    if case.expect is not None and rc in (0, 2):
        got = "ok" if rc == 0 else "refused"
        if got != case.expect:
            problems.append(f"expected {case.expect}, got {got}: {err.strip()[-300:]}")
    for d in (work, home, tmp):
        left = _listing(d)
        if left:
            problems.append(f"files left in {d.name}/: {left[:5]}")
    stray = [n for n in _listing(cache) if not re.fullmatch(r"damping_ratio_\w+\.json", n)]
    if stray:
        problems.append(f"files other than the damping-ratio cache in cache/: {stray[:5]}")
    now = _listing(inputs)
    if now != sorted(case.files):
        problems.append(f"the input folder changed: {now[:5]}")
    else:
        for n, data in before.items():
            if (inputs / n).read_bytes() != data:
                problems.append(f"the input {n} was modified")
    return Outcome(case, rc, out, err, seconds, problems)
