"""stagegym.errors: one home for every exception and warning."""

from __future__ import annotations

import pickle
import warnings

import pytest

from stagegym import errors

# the built-in base of each, which callers may catch
BUILTIN_BASES = {
    "CheckpointError": RuntimeError,
    "DemoError": Exception,
    "DemoNotFoundError": FileNotFoundError,
    "DemoFormatError": ValueError,
    "DemoMismatchError": ValueError,
    "DemoReplayError": RuntimeError,
    "DifferentRunError": ValueError,
    "ExtraNotInstalledError": ImportError,
    "HarnessError": RuntimeError,
    "MujocoGLError": RuntimeError,
    "RendererForkError": RuntimeError,
    "ResultsError": ValueError,
    "RunLockedError": RuntimeError,
    "RunWarning": UserWarning,
    "SimulatorNotInstalledError": ImportError,
    "SpecError": ValueError,
    "UnknownMethodError": KeyError,
    "UnknownTaskError": KeyError,
    "VulkanUnavailableError": RuntimeError,
}
ROOTS = {"StageGymError", "StageGymWarning"}


def test_every_class_is_listed_here() -> None:
    assert set(errors.__all__) == set(BUILTIN_BASES) | ROOTS


@pytest.mark.parametrize("name", sorted(set(errors.__all__) - ROOTS))
def test_one_root_and_the_builtin_base(name: str) -> None:
    cls = getattr(errors, name)
    root = errors.StageGymWarning if issubclass(cls, Warning) else errors.StageGymError
    assert issubclass(cls, root)
    assert issubclass(cls, BUILTIN_BASES[name])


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
