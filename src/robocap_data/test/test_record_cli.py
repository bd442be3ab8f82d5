"""`record`'s options come from RecordConfig: today's option names, one-line errors before anything starts."""

from pathlib import Path

import pytest

from robocap_data.bags import record


@pytest.mark.parametrize(("argv", "line"), [
    (["--duration", "nan"], "error: --duration: must be a number >= 0, got nan"),
    (["--tail", "-1"], "error: --tail: must be a number >= 0, got -1.0"),
    (["--duration", "5", "--actions", "2"], "error: --duration: give a duration or a number of actions, not both"),
    (["--storage", "zip"], "error: --storage: must be one of 'mcap', 'sqlite3', got 'zip'"),
    (["--actions", "x"], "error: --actions: must be an integer >= 0, got 'x'; run with --help for usage"),
])
def test_bad_options_are_one_line_and_exit_2(argv: list[str], line: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        record.main(["record", "--out", str(tmp_path / "bag"), *argv])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [line]
    assert not (tmp_path / "bag").exists()


def test_the_options_build_the_config() -> None:
    parser, options = record.build_parser()
    args = parser.parse_args(["--out", "b", "--actions", "3", "--tail", "2", "--best-effort", "--storage", "sqlite3"])
    config = options.build(record.RecordConfig, args, record.RecordConfig(out=args.out))
    assert config == record.RecordConfig(out="b", actions=3, tail_s=2.0, best_effort=True, storage="sqlite3")
