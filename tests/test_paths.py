"""Where the IBM library is looked for (workflow/paths.py), and what a missing one says to do."""

from __future__ import annotations

import pytest

from workflow import paths


def test_a_missing_library_says_what_to_do_for_each_way_it_is_found(tmp_path, monkeypatch):
    monkeypatch.setenv("ENTRAIN_LIBRARY", str(tmp_path / "none.so"))
    with pytest.raises(FileNotFoundError, match="ENTRAIN_LIBRARY names no file"):
        paths.require_library()
    monkeypatch.delenv("ENTRAIN_LIBRARY")
    monkeypatch.setattr(paths, "repo_root", lambda: tmp_path)  # an installed wheel: no Makefile, no build/
    with pytest.raises(FileNotFoundError, match="an installed entrain has no build/: set ENTRAIN_LIBRARY"):
        paths.require_library()
    (tmp_path / "Makefile").write_text("", encoding="utf-8")  # a checkout not yet set up
    with pytest.raises(FileNotFoundError, match="run `make setup` in the checkout"):
        paths.require_library()
    built = tmp_path / "build" / "lib" / "libentrainIBM.so"
    built.parent.mkdir(parents=True)
    built.write_bytes(b"")
    assert paths.require_library() == built
