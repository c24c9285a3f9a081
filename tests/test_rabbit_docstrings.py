"""Every public function and method of the RABBIT gait/controller modules documents each of its arguments."""
import inspect
import re

import pytest

import controllers.rabbit_iol as iol
import controllers.rabbit_iol_reference as iol_ref
import controllers.rabbit_ionmpc as ionmpc
import cosim.verification.rabbit_sim as sim
import experiments.rabbit_scenarios as scenarios
import models.hzd as hzd

MODULES = (hzd, iol, iol_ref, ionmpc, scenarios, sim)


def _public_callables():
    for mod in MODULES:
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isfunction(obj):
                yield f"{mod.__name__}.{name}", obj
            elif inspect.isclass(obj):
                for mname, meth in vars(obj).items():
                    if inspect.isfunction(meth) and not mname.startswith("_"):
                        yield f"{mod.__name__}.{name}.{mname}", meth


CALLABLES = sorted(_public_callables(), key=lambda kv: kv[0])


@pytest.mark.parametrize("name,func", CALLABLES, ids=[n for n, _ in CALLABLES])
def test_public_callable_documents_its_arguments(name, func):
    doc = inspect.getdoc(func)
    assert doc, f"{name} has no docstring"
    params = [p for p in inspect.signature(func).parameters if p not in ("self", "cls") and not p.startswith("_")]
    missing = [p for p in params if not re.search(rf"^\s*(?:\w+, )*{p}\b[^:\n]*:", doc, re.M)]
    assert not missing, f"{name} does not document {missing}"
