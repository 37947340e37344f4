"""stagegym.errors: one home for every exception, still importable from where it is raised."""

from __future__ import annotations

import importlib
import pickle
import warnings

import pytest

from stagegym import errors

# where each exception lived before stagegym.errors; users import them from there
OLD_HOMES = {
    "CheckpointError": "stagegym.checkpoints",
    "DemoError": "stagegym.demos.format",
    "DemoFormatError": "stagegym.demos.format",
    "DemoMismatchError": "stagegym.demos.format",
    "DemoNotFoundError": "stagegym.demos.format",
    "DemoReplayError": "stagegym.demos.format",
    "DifferentRunError": "stagegym.training",  # newer than stagegym.errors; raised there
    "ExtraNotInstalledError": "stagegym.extras",  # newer too; raised there
    "HarnessError": "stagegym.harness.runner",
    "MujocoGLError": "stagegym.envs._mujoco",
    "RendererForkError": "stagegym.core",
    "ResultsError": "stagegym.evaluation",
    "RunLockedError": "stagegym.runlock",
    "RunWarning": "stagegym.runlock",
    "SimulatorNotInstalledError": "stagegym.core",
    "SpecError": "stagegym.harness.spec",
    "StageGymDeprecationWarning": "stagegym.core",  # newer than stagegym.errors; core issues it
    "UnknownMethodError": "stagegym.harness.methods",
    "UnknownTaskError": "stagegym.specs",
    "VulkanUnavailableError": "stagegym.envs.maniskill",
}
# the built-in base each one had before, which callers may catch
BUILTIN_BASES = {
    "CheckpointError": RuntimeError,
    "DemoNotFoundError": FileNotFoundError,
    "DemoFormatError": ValueError,
    "DemoMismatchError": ValueError,
    "DemoReplayError": RuntimeError,
    "DifferentRunError": ValueError,  # check_same_run raised a bare ValueError before
    "ExtraNotInstalledError": ImportError,
    "HarnessError": RuntimeError,
    "MujocoGLError": RuntimeError,
    "RendererForkError": RuntimeError,
    "ResultsError": ValueError,
    "RunLockedError": RuntimeError,
    "RunWarning": UserWarning,
    "SimulatorNotInstalledError": ImportError,
    "SpecError": ValueError,
    "StageGymDeprecationWarning": DeprecationWarning,
    "UnknownMethodError": KeyError,
    "UnknownTaskError": KeyError,
    "VulkanUnavailableError": RuntimeError,
}
ROOTS = {"StageGymError", "StageGymWarning"}


def test_every_class_is_listed_here() -> None:
    assert set(errors.__all__) == set(OLD_HOMES) | ROOTS


@pytest.mark.parametrize("name", sorted(set(errors.__all__) - ROOTS))
def test_one_root_and_the_old_base(name: str) -> None:
    cls = getattr(errors, name)
    root = errors.StageGymWarning if issubclass(cls, Warning) else errors.StageGymError
    assert issubclass(cls, root)
    assert issubclass(cls, BUILTIN_BASES.get(name, Exception))


@pytest.mark.parametrize("name", sorted(OLD_HOMES))
def test_old_import_path_is_the_same_class(name: str) -> None:
    old = importlib.import_module(OLD_HOMES[name])
    assert getattr(old, name) is getattr(errors, name)
    assert name in old.__all__


def test_package_level_exports_are_the_same_classes() -> None:
    import stagegym
    import stagegym.demos
    import stagegym.harness

    assert stagegym.UnknownTaskError is errors.UnknownTaskError
    assert stagegym.SimulatorNotInstalledError is errors.SimulatorNotInstalledError
    assert stagegym.demos.DemoError is errors.DemoError
    assert stagegym.harness.SpecError is errors.SpecError
    assert stagegym.harness.HarnessError is errors.HarnessError


def test_demo_errors_share_their_family_root() -> None:
    for name in ("DemoNotFoundError", "DemoFormatError", "DemoMismatchError", "DemoReplayError"):
        assert issubclass(getattr(errors, name), errors.DemoError)


@pytest.mark.parametrize("cls", [errors.UnknownTaskError, errors.UnknownMethodError])
def test_unknown_name_errors_print_their_message_unquoted(cls: type[Exception]) -> None:
    assert str(cls("unknown 'x'. Known: a, b")) == "unknown 'x'. Known: a, b"
    assert str(cls()) == ""


def test_lookup_errors_from_the_registries() -> None:
    from stagegym.harness.methods import get_method
    from stagegym.specs import get_spec

    with pytest.raises(errors.StageGymError, match="PegInsertion"):
        get_spec("PegInsertio")
    with pytest.raises(KeyError, match="Known"):
        get_method("no-such-method")


def test_run_locked_error_names_the_holder(tmp_path) -> None:
    exc = errors.RunLockedError(tmp_path, {"pid": 12, "host": "box"})
    assert (exc.run_dir, exc.pid, exc.host) == (tmp_path, 12, "box")
    assert str(tmp_path / "run.lock") in str(exc)


def test_warnings_are_catchable_by_their_root() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.warn("stale lock", errors.RunWarning, stacklevel=1)
    assert issubclass(caught[0].category, errors.StageGymWarning)


def test_plain_errors_still_pickle() -> None:
    # multiprocessing workers send errors back to the parent pickled
    exc = pickle.loads(pickle.dumps(errors.DemoFormatError("bad file")))
    assert type(exc) is errors.DemoFormatError and str(exc) == "bad file"
