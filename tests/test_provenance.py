"""Provenance of a result: the commit and dirty flag of the package's own checkout.

The flag decides whether a table says "(with uncommitted changes)" beside its commit, so each
of its states is checked on a throwaway repository laid out like this one (src/objnav inside).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from objnav.eval import provenance

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="no git on this machine")


def _git(repo: Path, *args: str) -> str:
    out = subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


@pytest.fixture()
def checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    """A committed repository with a package dir and a test dir; provenance looks at the package."""
    repo = tmp_path / "repo"
    package = repo / "src" / "objnav"
    package.mkdir(parents=True)
    (repo / "tests").mkdir()
    (package / "core.py").write_text("A = 1\n")
    (repo / "tests" / "test_core.py").write_text("B = 1\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "first")
    monkeypatch.setattr(provenance, "PACKAGE_DIR", package)
    return repo, package


def test_clean_checkout_names_head_and_is_not_dirty(checkout: tuple[Path, Path]) -> None:
    repo, _ = checkout
    assert provenance.git_commit() == {"git_commit": _git(repo, "rev-parse", "HEAD"), "git_dirty": False}
    assert provenance.short_commit() == _git(repo, "rev-parse", "--short", "HEAD")


def test_changed_package_file_is_dirty(checkout: tuple[Path, Path]) -> None:
    repo, package = checkout
    (package / "core.py").write_text("A = 2\n")
    assert provenance.git_commit() == {"git_commit": _git(repo, "rev-parse", "HEAD"), "git_dirty": True}
    _git(repo, "add", "-A")  # staged but not committed is still not HEAD's code
    assert provenance.git_commit()["git_dirty"] is True


def test_untracked_files_and_changes_outside_the_package_are_not_dirty(checkout: tuple[Path, Path]) -> None:
    repo, package = checkout
    (package / "scratch.py").write_text("C = 3\n")  # untracked: not imported code of HEAD's
    (repo / "tests" / "test_core.py").write_text("B = 2\n")  # tracked, but outside src/objnav
    assert provenance.git_commit()["git_dirty"] is False


def test_new_commit_moves_the_commit(checkout: tuple[Path, Path]) -> None:
    repo, package = checkout
    first = provenance.git_commit()["git_commit"]
    (package / "core.py").write_text("A = 3\n")
    _git(repo, "commit", "-q", "-am", "second")
    now = provenance.git_commit()
    assert now["git_commit"] != first and now == {"git_commit": _git(repo, "rev-parse", "HEAD"), "git_dirty": False}


def test_outside_a_checkout_both_are_unknown(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "site-packages" / "objnav"
    package.mkdir(parents=True)
    monkeypatch.setattr(provenance, "PACKAGE_DIR", package)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))  # git must not find a repository above
    assert provenance.git_commit() == {"git_commit": None, "git_dirty": None}
    assert provenance.short_commit() == "unknown"
