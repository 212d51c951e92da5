"""Hostile input through the command line, as a user running other people's scene files on
a shared host would meet it (issue 30): every case of the corpus (tests/fuzz/fuzz_corpus.py,
which documents the cases and the outcome classes) is a clean run or a clean refusal.

The default run takes a fixed sample of ``DEFAULT_SAMPLE`` mutation cases plus every crafted
and command-line case (at least 200 in all); ``-m slow`` runs every case. Cases run
``warpscrew run --check`` concurrently (``WARPSCREW_FUZZ_WORKERS``, default 3), each in a
subprocess under a memory and a time limit. A hypothesis test draws ``--set`` overrides
through the same harness, and another drives the SceneBuilder into the Warp-free run plan.
"""

from __future__ import annotations

import collections
import math
import os
import random
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import fuzz_corpus as fc  # noqa: E402

#: mutation cases in the default run (the crafted and command-line cases all run)
DEFAULT_SAMPLE = 170
WORKERS = int(os.environ.get("WARPSCREW_FUZZ_WORKERS", "3"))
ESCAPE = Path("/tmp/warpscrew-fuzz-escape")


def _sample(cases: list[fc.Case], k: int) -> list[fc.Case]:
    """A fixed sample, stratified over the scenes: the same cases on every run."""
    by_scene: dict[str, list[fc.Case]] = collections.defaultdict(list)
    for c in cases:
        by_scene[c.id.split("-")[0]].append(c)
    rng = random.Random(30)
    out: list[fc.Case] = []
    per = math.ceil(k / len(by_scene))
    for name in sorted(by_scene):
        group = by_scene[name]
        out += rng.sample(group, min(per, len(group)))
    return out[:k] if len(out) > k else out


def _run_all(cases: list[fc.Case], root: Path) -> list[fc.Outcome]:
    import resource
    import time

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=WORKERS) as pool:
        out = list(pool.map(lambda c: fc.run_case(c, root), cases))
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    print(
        f"{len(cases)} cases in {time.perf_counter() - t0:.1f} s wall, {cpu:.1f} s CPU "
        f"({cpu / len(cases):.2f} s a case) with {WORKERS} workers"
    )
    return out


def _report(outcomes: list[fc.Outcome]) -> str:
    counts = collections.Counter((o.case.kind, o.cls) for o in outcomes)
    slow = max(outcomes, key=lambda o: o.seconds)
    refused = [o.seconds for o in outcomes if o.cls == "refused"]
    refused.sort()
    med = refused[len(refused) // 2] if refused else float("nan")
    return (
        f"{len(outcomes)} cases: "
        + ", ".join(f"{k}/{c}: {n}" for (k, c), n in sorted(counts.items()))
        + f"; median refusal {med:.2f} s; slowest {slow.case.id} {slow.seconds:.1f} s"
    )


def _check(outcomes: list[fc.Outcome]) -> None:
    bad = [o for o in outcomes if o.problems]
    print(_report(outcomes))
    assert not ESCAPE.exists(), "a scene name wrote outside the working folder"
    assert not bad, "\n".join(
        f"{o.case.id}: {'; '.join(o.problems)} | stderr: {o.stderr.strip()[-400:]}"
        for o in bad[:20]
    )


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[list[fc.Case], list[fc.Case]]:
    crafted = fc.crafted_cases(tmp_path_factory.mktemp("crates"))
    return crafted, fc.mutation_cases()


def test_corpus_covers_every_packaged_scene(corpus):
    crafted, mutations = corpus
    scenes = set(fc.packaged_scenes())
    assert {c.id.split("-")[0] for c in mutations} == scenes
    assert {c.id.split("-")[1] for c in crafted if c.id.startswith("crate-")} == scenes
    assert len(crafted) + DEFAULT_SAMPLE >= 200


def test_fuzz_sample(corpus, tmp_path):
    """The default run: every crafted and command-line case and a fixed mutation sample."""
    crafted, mutations = corpus
    cases = crafted + _sample(mutations, DEFAULT_SAMPLE)
    assert len(cases) >= 200
    _check(_run_all(cases, tmp_path))


@pytest.mark.slow
def test_fuzz_all(corpus, tmp_path):
    crafted, mutations = corpus
    _check(_run_all(crafted + mutations, tmp_path))


# ---- property-based: --set overrides --------------------------------------------------------
_SET_KEYS = [
    "name",
    "duration",
    "gravity",
    "screw.length",
    "screw.tube_diameter",
    "screw.rpm",
    "screw.fibre_gap",
    "screw.fibre_segments",
    "screw.starts",
    "time_step.dt",
    "time_step.force",
    "settings.cuda_graphs",
    "settings.fibre_fibre_contact",
    "settings.contacts_per_particle",
    "settings.neighbour_skin",
    "settings.coarse_graining",
    "output.every_time",
    "output.every_steps",
    "output.speed_bins",
    "fills.0.count",
    "fills.0.radius",
    "materials.starch.youngs_modulus",
    "interactions.starch/starch.restitution",
]
_SET_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e300", "1e-300", "true", "x", "", "1,2"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**12), 10**12).map(str),
)


@settings(
    max_examples=int(os.environ.get("WARPSCREW_FUZZ_SET_EXAMPLES", "20")),
    deadline=None,
    derandomize=True,
    # each example is a process: report the failing one as drawn (shrinking took > 5 min)
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(key=st.sampled_from(_SET_KEYS), value=_SET_VALUES)
@example(key="screw.starts", value="74")  # found by this test: an out-of-memory in the fill
@example(key="fills.0.radius", value="5e-324")  # found by this test: an inf lattice count
def test_set_overrides_run_or_refuse_cleanly(tmp_path_factory, key, value):
    root = tmp_path_factory.mktemp("set")
    case = fc.Case("set", {}, "flexible_screw", ["--set", f"{key}={value}"], kind="set")
    out = fc.run_case(case, root)
    assert not out.problems, (key, value, out.problems, out.stderr[-400:])


# ---- property-based: the builder ------------------------------------------------------------
_SIZES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 1000.0, 2000.0, 1e-3]),
)


@settings(max_examples=int(os.environ.get("WARPSCREW_FUZZ_BUILDER_EXAMPLES", "60")), deadline=None)
@given(
    count=st.one_of(st.integers(-5, 10**13), st.sampled_from([0, 20, 2**40])),
    radius=_SIZES,
    box=_SIZES,
    dt=st.one_of(st.none(), _SIZES),
    duration=_SIZES,
    screw_length=st.one_of(st.none(), _SIZES),
)
def test_builder_plans_or_refuses(count, radius, box, dt, duration, screw_length):
    """Any builder call ends in a valid scene whose Warp-free run plan is within budget, or in
    one WarpscrewError; never another exception, never an allocation past the budget."""
    import warpscrew as ws
    from warpscrew import budget
    from warpscrew.preflight import plan_run

    old = budget.MAX_MEMORY
    budget.MAX_MEMORY = 256 * 2**20  # whatever the host: no case may allocate more
    try:
        b = ws.SceneBuilder(name="prop")
        b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
        b.set_interaction("m", "m", restitution=0.5, friction=0.5)
        if screw_length is not None:
            for name in ("nylon66", "pvc"):
                b.add_material(name, youngs_modulus=3e9, poisson_ratio=0.3, density=1100.0)
            for a, c in (
                ("m", "nylon66"),
                ("m", "pvc"),
                ("nylon66", "pvc"),
                ("nylon66", "nylon66"),
            ):
                b.set_interaction(a, c, restitution=0.5, friction=0.4)
            b.add_screw(length=screw_length, blade="fibre")
        b.add_fill(count=count, radius=radius, material="m", box_lo=(0, 0, 0), box_hi=(box,) * 3)
        if dt is not None:
            b.set_time_step(dt=dt)
        try:
            scene = b.build()
            scene = ws.Scene(
                **{
                    **{f: getattr(scene, f) for f in scene.__dataclass_fields__},
                    "duration": duration,
                }
            ).validate()
            plan = plan_run(scene, "cpu")
        except ws.WarpscrewError as err:
            msg = str(err)
            assert msg and "\n" not in msg and " = " in msg, msg
            return
        assert plan.estimate.total <= budget.MAX_MEMORY
        assert plan.dt >= budget.DT_MIN and plan.steps <= budget.MAX_STEPS
    finally:
        budget.MAX_MEMORY = old
