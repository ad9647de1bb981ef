"""Bad arguments to any shapeball command are one line on stderr and exit status 2."""

import pytest

from shapeball_env.cli import main


@pytest.mark.parametrize(
    "argv",
    [
        ["bogus"],
        ["emulate", "--k1", "nan"],
        ["emulate", "--balls", "0"],
        ["evaluate", "--episodes", "many"],
        ["sysid", "--no-such-flag"],
        ["train", "--timesteps", "0"],
    ],
)
def test_a_bad_argument_is_one_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0] and "--help" in err[0], err
