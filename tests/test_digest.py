"""Content digests (planner/digest.py) and pair names (planner/pairs.py), by hand: a file's sha256 in
chunks, a folder's over its files' names and contents, and `<skill>__<model>` both ways."""

from __future__ import annotations

import hashlib
import shutil

import pytest

from planner.constants import MODELS, SKILLS
from planner.digest import sha256_file, sha256_tree
from planner.pairs import pair_name, split_pair_name


def test_a_files_digest_is_its_sha256_across_chunk_boundaries(tmp_path):
    for size in (0, 1, (1 << 20) - 1, 1 << 20, (1 << 20) + 1, 3 * (1 << 20) + 7):
        data = bytes(i % 251 for i in range(size))
        f = tmp_path / f"f{size}"
        f.write_bytes(data)
        assert sha256_file(f) == hashlib.sha256(data).hexdigest() == sha256_tree(f), size


def _bag(root):
    (root / "sub").mkdir(parents=True)
    (root / "metadata.yaml").write_text("version: 9\n")
    (root / "b.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 10)
    (root / "sub" / "a.txt").write_text("notes")
    return root


def test_a_folders_digest_is_over_its_files_relative_names_and_contents(tmp_path):
    bag = _bag(tmp_path / "bag")
    by_hand = hashlib.sha256()
    for rel in ("b.mcap", "metadata.yaml", "sub/a.txt"):  # a folder's files before its subfolders', by name
        by_hand.update(rel.encode() + b"\0" + sha256_file(bag / rel).encode())
    assert sha256_tree(bag) == by_hand.hexdigest()
    copy = shutil.copytree(bag, tmp_path / "elsewhere" / "copy")  # the same recording in another place
    assert sha256_tree(copy) == sha256_tree(bag)
    (copy / "sub" / "a.txt").rename(copy / "sub" / "c.txt")  # the same bytes under another name
    assert sha256_tree(copy) != sha256_tree(bag)
    (copy / "sub" / "c.txt").rename(copy / "sub" / "a.txt")
    (copy / "metadata.yaml").write_text("version: 8\n")
    assert sha256_tree(copy) != sha256_tree(bag)


def test_pair_names_go_both_ways_and_refuse_what_is_no_pair():
    for skill in SKILLS:
        for model in MODELS:
            assert split_pair_name(pair_name(skill, model)) == (skill, model)
    assert pair_name("pick", "simulator") == "pick__simulator"
    for bad in ("pick_simulator", "pick__", "__simulator", "grasp__simulator", "pick__oracle", "pick__simulator__x"):
        with pytest.raises(ValueError, match="not a <skill>__<model> pair name"):
            split_pair_name(bad)
