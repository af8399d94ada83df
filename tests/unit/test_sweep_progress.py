"""The sweep's progress line in a log (not a terminal)."""
from xval.sweep import SweepProgress


def test_sweep_progress_in_a_log_writes_a_line_only_when_the_counts_change(capsys):
    # a non-terminal stderr (a CI log) must not get the same line every few seconds
    p = SweepProgress.__new__(SweepProgress)
    p.quiet, p.tty, p.every, p._last, p._last_head = False, False, 120.0, 0.0, ""
    lines = iter(["sweep: 0/4 done, 2 running, 2 left | ETA 5 s | a strain 0.1/2",
                  "sweep: 0/4 done, 2 running, 2 left | ETA 4 s | a strain 0.2/2",
                  "sweep: 1/4 done, 2 running, 1 left | ETA 3 s | b strain 0.1/2"])
    p.line = lambda running: next(lines)
    for force in (False, True, True):
        p.update([], force=force)
    err = capsys.readouterr().err.splitlines()
    assert [e.split(" | ")[0] for e in err] == ["sweep: 0/4 done, 2 running, 2 left",
                                                "sweep: 1/4 done, 2 running, 1 left"]
