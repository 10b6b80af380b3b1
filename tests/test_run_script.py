"""retarget.errors.run_script: the exit path every example script shares."""

from __future__ import annotations

import pytest

from retarget.errors import InputError, UnknownNameError, run_script


@pytest.mark.parametrize("returned, code", [(0, 0), (None, None), (1, 1), (3, 3)])
def test_exit_code_is_mains_return_value(returned, code) -> None:
    with pytest.raises(SystemExit) as info:
        run_script(lambda: returned)
    assert info.value.code == code


@pytest.mark.parametrize("error", [InputError("no frames", file="a.csv"), UnknownNameError("motion", "wav", ["wave"])])
def test_retarget_error_becomes_one_error_line(error) -> None:
    def main() -> int:
        raise error

    with pytest.raises(SystemExit) as info:
        run_script(main)
    assert info.value.code == f"error: {error}"
    assert info.value.__cause__ is None and info.value.__suppress_context__


def test_other_exceptions_are_not_hidden() -> None:
    def main() -> int:
        raise ZeroDivisionError("bug")

    with pytest.raises(ZeroDivisionError, match="bug"):
        run_script(main)
