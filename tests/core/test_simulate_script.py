"""scripts/simulate.py says what it downloads before it does, and what its progress line's fold is."""
import pathlib
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "scripts")]


def test_simulate_says_what_it_downloads_and_what_the_fold_is(monkeypatch, tmp_path, capsys):
    import build_template
    import simulate
    from humanmodel_addon.core.simulation import shape

    assert simulate.fold_text("right") == "a cloth fold near the right armpit"
    assert simulate.fold_text(None) == "no cloth fold near the armpits"
    monkeypatch.setattr(shape, "find_anny_wheel", lambda root=None: None)
    calls = []

    def fetch():
        calls.append(capsys.readouterr().out)  # what was said before the download started
        raise SystemExit("offline")

    monkeypatch.setattr(build_template, "fetch_anny_wheel", fetch)
    with pytest.raises(SystemExit):
        simulate.shape_targets()
    (said,) = calls
    assert "downloading the anny==0.6.2 wheel (about 48 MB, once)" in said and "body shapes" in said
