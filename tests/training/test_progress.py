"""Progress bars (training/progress.py): quiet in a pipe, off on request."""

import time

from hpsp.training.progress import PIPE_INTERVAL_S, progress_bar


def test_a_progress_bar_into_a_pipe_redraws_every_few_seconds(capsys):
    """In a pipe (a log file) a bar writes a line per redraw: at most every 10 s, not one per
    update (a 40 s render once wrote 1,100 lines). pytest's captured stderr is not a terminal."""
    bar = progress_bar(total=1000, progress=True)
    start = time.perf_counter()
    for _ in range(1000):
        bar.update(1)
        time.sleep(0.001)
    bar.close()
    assert time.perf_counter() - start < PIPE_INTERVAL_S
    assert bar.mininterval == PIPE_INTERVAL_S
    lines = [x for x in capsys.readouterr().err.replace("\r", "\n").splitlines() if x.strip()]
    assert 1 <= len(lines) <= 3, lines  # the first draw and the last
    assert progress_bar(total=1, progress=False).disable
