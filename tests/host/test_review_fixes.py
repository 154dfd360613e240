# The review's findings: each defect as the reviewer met it, refused in one line or fixed.
import pytest

from ddr.cli import main


def usage_error(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    for w in words if isinstance(words, tuple) else (words,):
        assert w in err, err
    return err


@pytest.mark.parametrize("command", ["console", "monitor"])
@pytest.mark.parametrize("baud", ["2147483648", "49", "0"])
def test_baud_outside_the_serial_range_is_refused_by_the_parser(capsys, command, baud):
    usage_error(capsys, [command, "--port", "/dev/null", "--baud", baud], ("--baud", "50 to 4000000"))
