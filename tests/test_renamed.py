"""The renamed classes: the new names are the public ones, the old names still work and warn."""

from __future__ import annotations

import importlib
import pickle
import subprocess
import sys

import numpy as np
import pytest

import trailersim as ts
from trailersim._renamed import RENAMED
from trailersim.control.corridor import CorridorQP
from trailersim.control.mpc import LTVMPC, MPCSettings
from trailersim.control.smc import SlidingModeLaw

#: every module that exported an old name, with the old names it exported
HOMES = [("trailersim", "MPCController"), ("trailersim", "SMCController"),
         ("trailersim.control", "MPCController"), ("trailersim.control", "SMCController"),
         ("trailersim.control.mpc", "MPCController"), ("trailersim.control.smc", "SMCController")]


def test_the_package_exposes_the_new_names():
    assert ts.LTVMPC is LTVMPC and ts.SlidingModeLaw is SlidingModeLaw
    for old, new in RENAMED.items():
        assert new in ts.__all__ and old not in ts.__all__
        assert new in importlib.import_module("trailersim.control").__all__


@pytest.mark.parametrize(("module", "old"), HOMES)
def test_an_old_name_is_the_new_class_with_a_warning(module, old):
    new = RENAMED[old]
    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=new):
        cls = getattr(mod, old)
    assert cls is getattr(mod, new)


def test_the_old_names_work_in_import_statements_and_isinstance():
    with pytest.warns(DeprecationWarning, match="LTVMPC"):
        from trailersim.control.mpc import MPCController
    with pytest.warns(DeprecationWarning, match="SlidingModeLaw"):
        from trailersim import SMCController
    mpc = LTVMPC(MPCSettings())
    assert isinstance(mpc, MPCController) and MPCController is LTVMPC
    assert SMCController is SlidingModeLaw


def test_a_script_written_against_the_old_names_runs_unchanged():
    """In a fresh process: the old names, ``kind=`` and a positional vehicle give the same MPC
    step as the new names; the old names warn, and only they."""
    code = """if True:
        import warnings
        warnings.simplefilter("error")
        import numpy as np
        import trailersim as ts
        from trailersim.control.mpc import LTVMPC, MPCSettings
        new = LTVMPC(MPCSettings(), model="passive").step([0.1, 0.0, 0.0], [0.0, 0.0], 0.12, 0.1)
        warnings.simplefilter("ignore")
        olds = [ts.MPCController(ts.MPCSettings(), kind="passive"),
                ts.MPCController(ts.MPCSettings(), "passive")]
        for mpc in olds:
            assert mpc.model == "passive" and type(mpc) is LTVMPC
            step = mpc.step([0.1, 0.0, 0.0], [0.0, 0.0], 0.12, 0.1)
            assert np.array_equal(step.dubar, new.dubar)
        smc = ts.SMCController(ts.PassiveVehicle(), ts.SMCSettings())
        assert type(smc) is ts.SlidingModeLaw
    """
    subprocess.run([sys.executable, "-c", code], check=True)


def test_kind_is_the_deprecated_name_of_model():
    with pytest.warns(DeprecationWarning, match="model="):
        old = LTVMPC(MPCSettings(), kind="passive")
    assert old.model == "passive" and (old.n, old.m) == (3, 2)
    with pytest.warns(DeprecationWarning, match=r"\.model"):
        assert old.kind == "passive"
    assert LTVMPC(MPCSettings(), "passive") == LTVMPC(MPCSettings(), model="passive") == old
    assert LTVMPC().model == "active" and LTVMPC().settings == MPCSettings()
    with pytest.raises(TypeError, match="once"):
        LTVMPC(MPCSettings(), model="active", kind="active")
    with pytest.raises(TypeError):
        LTVMPC(MPCSettings(), "active", False, "passive")  # kind is keyword only


def test_the_corridor_subclass_takes_model_and_the_deprecated_kind():
    with pytest.warns(DeprecationWarning, match=r"CorridorQP\(kind=\.\.\.\)"):
        old = CorridorQP(MPCSettings(), kind="active", fast=True)
    new = CorridorQP(MPCSettings(), model="active", fast=True)
    assert isinstance(new, LTVMPC) and new.compiled and old == new


def test_an_ltvmpc_pickles_and_an_unknown_name_is_still_an_attribute_error():
    mpc = LTVMPC(MPCSettings(), model="active")
    step = mpc.step(np.array([0.1, 0.0, 0.0, 0.0]), np.zeros(3), 0.12, 0.1)
    again = pickle.loads(pickle.dumps(mpc))
    assert again == mpc and np.array_equal(again._plan, mpc._plan) and step.ok
    for module in ("trailersim", "trailersim.control", "trailersim.control.mpc"):
        assert not hasattr(importlib.import_module(module), "no_such_name")
    assert not hasattr(importlib.import_module("trailersim.control.mpc"), "SMCController")


def test_a_former_module_path_is_an_attribute_of_the_package_too():
    """``ts.disturbance``, ``ts.faults`` and the other former top-level modules are attributes of
    ``import trailersim as ts``, as they were before the rooms, and the very modules."""
    import trailersim as ts
    from trailersim.analysis import metrics
    from trailersim.sim import disturbance, faults

    assert ts.disturbance is disturbance and ts.faults is faults and ts.metrics is metrics
