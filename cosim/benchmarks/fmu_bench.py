"""Per-communication-step cost of each FMU: through fmpy, with the same loop called from C as the baseline.

One step = ``fmi2DoStep`` (which also computes the outputs) + ``fmi2GetReal`` of the Real outputs, at the
declaration's nominal ``step_size``, from the declaration's ``lifecycle_inputs`` (each sample restarts from
them). ``fmu.<name>.do_step``: fmpy samples, baseline ``c_direct`` (fmus/tools/fmu_driver.c bench mode).
A declaration's ``check_cases`` may set ``bench_steps`` (steps per sample) and ``bench_repeats`` (samples) for
FMUs whose step costs milliseconds (the 3D plants).
"""
from __future__ import annotations

from cosim.benchmarks.registry import Samples, benchmark, time_call

REPEATS = 30
STEPS_PER_SAMPLE = 200


def _fmus():
    from fmus import build

    return build.fmu_names()


def fmpy_step_cost(name: str, steps: int, repeats: int) -> list[float]:
    """Microseconds per communication step (``fmi2DoStep`` + ``fmi2GetReal`` of the Real outputs) of FMU
    ``name`` through fmpy, from its declaration's ``lifecycle_inputs``: ``repeats`` samples of ``steps`` steps."""
    from fmus import build
    from fmus.toolchain import harness

    decl = build.load_declaration(name)
    path = build.ensure_built(name)
    s = harness.FmpySession(path, decl, instance_name="bench")
    params = {k: v for k, v in decl.lifecycle_inputs.items()}
    out_vr = [decl.vr(v.name) for v in decl.variables if v.causality == "output" and v.type == "Real"]
    h = decl.step_size
    fmu = s.fmu
    state = {"n": 0}

    def one_sample():
        s.start(params)
        state["n"] = 0
        for _ in range(steps):
            fmu.doStep(state["n"] * h, h)
            fmu.getReal(out_vr)
            state["n"] += 1

    try:
        # time_call gives the mean per sample; divide by the steps in a sample (restart cost included,
        # amortised over the steps of a sample, about 1 % at 200 steps).
        return [v / steps for v in time_call(one_sample, repeats)]
    finally:
        s.close()


def c_step_cost(name: str, steps: int, repeats: int) -> list[float]:
    """The same loop called from C (fmus/tools/fmu_driver.c bench mode), microseconds per step."""
    from fmus import build
    from fmus.toolchain import harness

    return harness.c_step_cost(build.ensure_built(name), build.load_declaration(name), repeats, steps)


def _bench(name):
    def run() -> Samples:
        from fmus import build

        decl = build.load_declaration(name)
        steps = int(decl.check_cases.get("bench_steps", STEPS_PER_SAMPLE))
        repeats = int(decl.check_cases.get("bench_repeats", REPEATS))
        c_samples = c_step_cost(name, steps * 10, repeats)
        return Samples(fmpy_step_cost(name, steps, repeats), baseline="c_direct", baseline_values=c_samples)
    return run


for _name in _fmus():
    benchmark(f"fmu.{_name}.do_step", unit="us")(_bench(_name))
