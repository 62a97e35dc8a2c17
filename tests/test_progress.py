"""The progress reporter: silent by default, one rewritten line on a terminal."""

import io

from skellod_cli import progress


def test_silent_does_nothing():
    p = progress.SILENT
    p.task("x", 3)
    p.advance(2, "a")
    p.done()


def test_stderr_progress_draws_and_clears():
    stream = io.StringIO()
    p = progress.StderrProgress(stream)
    p.INTERVAL = 0.0
    p.task("verify", 4)
    p.advance(1, "Walk")
    p.advance(1)
    text = stream.getvalue()
    assert "verify" in text and "2/4" in text and "Walk" in text and "ETA" in text
    p.done()
    assert stream.getvalue().endswith("\r\x1b[K")
    before = stream.getvalue()
    p.done()  # nothing shown: nothing to clear
    assert stream.getvalue() == before


def test_unknown_total_counts():
    stream = io.StringIO()
    p = progress.StderrProgress(stream)
    p.INTERVAL = 0.0
    p.task("reading")
    p.advance(5)
    assert "reading  5" in stream.getvalue()
