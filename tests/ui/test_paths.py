"""Names from the browser never leave their directories."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stereoviz.errors import ConfigError
from stereoviz.ui.paths import atomic_write_bytes, confined_path, list_files, sanitize_filename


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("default_fused_t012.300s", "default_fused_t012.300s"),
        ("../../etc/passwd", "etc_passwd"),
        ("a b/c\\d", "a_b_c_d"),
        ("..", "export"),
        (".hidden", "hidden"),
        ("x..y", "x.y"),
        ("évènement", "v_nement"),
        ("", "export"),
        ("a" * 200, "a" * 80),
    ],
)
def test_sanitize_filename(name: str, expected: str) -> None:
    assert sanitize_filename(name) == expected


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    root = tmp_path / "recordings"
    (root / "sub").mkdir(parents=True)
    (root / "a.mcap").write_bytes(b"x")
    (root / "sub" / "b.mcap").write_bytes(b"x")
    (root / ".hidden.mcap").write_bytes(b"x")
    (root / "notes.txt").write_text("x")
    outside = tmp_path / "secret.mcap"
    outside.write_bytes(b"x")
    os.symlink(outside, root / "escape.mcap")
    os.symlink(root / "a.mcap", root / "alias.mcap")  # a link that stays inside is fine
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "c.mcap").write_bytes(b"x")
    os.symlink(tmp_path / "elsewhere", root / "linkdir")
    return root


def test_listing_is_confined(tree: Path) -> None:
    assert list_files(tree, ".mcap") == ["a.mcap", "alias.mcap", "sub/b.mcap"]


def test_confined_path_accepts_inside_names(tree: Path) -> None:
    assert confined_path(tree, "sub/b.mcap") == (tree / "sub" / "b.mcap").resolve()
    assert confined_path(tree, "alias.mcap") == (tree / "a.mcap").resolve()


@pytest.mark.parametrize(
    ("name", "pattern"),
    [
        ("../secret.mcap", r"'\.\.' would leave the directory"),
        ("sub/../../secret.mcap", r"'\.\.' would leave the directory"),
        ("/etc/passwd", r"absolute path '/etc/passwd' refused"),
        ("~/x.mcap", r"absolute path"),
        ("C:/x.mcap", r"absolute path"),
        ("escape.mcap", r"resolves outside the directory"),
        ("linkdir/c.mcap", r"resolves outside the directory"),
        ("sub\\b.mcap", r"invalid file name"),
        ("", r"invalid file name"),
        ("nope.mcap", r"'nope\.mcap' not found"),
    ],
)
def test_confined_path_refuses_escapes(tree: Path, name: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        confined_path(tree, name)


def test_atomic_write_replaces_whole_file(tmp_path: Path) -> None:
    target = tmp_path / "out" / "f.bin"
    atomic_write_bytes(target, b"first")
    atomic_write_bytes(target, b"second")
    assert target.read_bytes() == b"second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["f.bin"]
