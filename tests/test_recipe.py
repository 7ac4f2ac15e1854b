"""Recipes that extend others: what is inherited, what replaces, and the errors of a broken chain."""

import dataclasses
from pathlib import Path

import pytest

from cli_helpers import assert_user_error, pipe
from pipeline.recipe import RecipeError, load_recipe, merged


def test_tables_merge_key_by_key_and_other_values_replace():
    base = {"a": 1, "t": {"x": 1, "y": [1, 2], "u": {"p": 1, "q": 2}}, "l": [1]}
    top = {"t": {"y": [3], "u": {"q": 5}}, "l": [2, 3], "b": 2}
    assert merged(base, top) == {"a": 1, "b": 2, "l": [2, 3], "t": {"x": 1, "y": [3], "u": {"p": 1, "q": 5}}}
    assert base == {"a": 1, "t": {"x": 1, "y": [1, 2], "u": {"p": 1, "q": 2}}, "l": [1]}  # untouched
    assert merged({"t": [1]}, {"t": {"x": 1}}) == {"t": {"x": 1}}  # a table over a list replaces it


def test_a_user_recipe_extends_a_built_in_one(tmp_path):
    paper = load_recipe("paper")
    mine = tmp_path / "mine.toml"
    mine.write_text('extends = "paper"\n[collect]\nepisodes = { rod-in-box = 5 }\n[eval]\ntrials = 7\n'
                    'methods = ["ours"]\n')
    rec = load_recipe(str(mine))
    assert rec.name == "mine"  # the file's own name, never the base's
    assert rec.collect.episodes == {"rod-in-box": 5, "rod-in-drawer": 17}  # a table by task merges
    assert rec.eval.trials == 7 and rec.eval.methods == ("ours",)  # a list replaces
    assert rec.eval == dataclasses.replace(paper.eval, trials=7, methods=("ours",))  # the rest of [eval] kept
    assert dataclasses.replace(rec, name=paper.name, source=paper.source, collect=paper.collect,
                               eval=paper.eval) == paper  # every other section is paper's


def test_the_built_in_chain_is_the_files_it_extends_plus_their_own_lines():
    paper, large = load_recipe("paper"), load_recipe("large")
    assert large.collect.episodes == {"rod-in-box": 78, "rod-in-drawer": 51}
    assert dataclasses.replace(large, name=paper.name, source=paper.source,
                               collect=dataclasses.replace(large.collect, episodes=paper.collect.episodes)) == paper


def test_extends_is_relative_to_the_extending_file_and_chains(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "base.toml").write_text('extends = "small"\nseed = 9\n[train]\npatience = 3\n')
    (tmp_path / "sub" / "mid.toml").write_text('extends = "base.toml"\n[train]\nmax_epochs = 11\n')
    monkeypatch.chdir(tmp_path)  # not the folder of the files
    rec = load_recipe("sub/mid.toml")
    assert (rec.name, rec.seed, rec.train.patience, rec.train.max_epochs) == ("mid", 9, 3, 11)
    assert rec.collect == load_recipe("small").collect


@pytest.mark.parametrize("files, words", [
    ({"a.toml": 'extends = "b.toml"', "b.toml": 'extends = "a.toml"'}, ["extends itself", "a.toml -> b.toml -> a.toml"]),
    ({"a.toml": 'extends = "a.toml"'}, ["extends itself"]),
    ({"a.toml": 'extends = "no-such-recipe"'}, ["extends 'no-such-recipe' not found", "paper-rounds"]),
    ({"a.toml": "extends = 3"}, ["extends must be a recipe's name or a TOML file's path, got 3"]),
    ({"a.toml": 'extends = "b.toml"', "b.toml": "[train\n"}, ["b.toml: not valid TOML"]),
    ({"a.toml": 'extends = "small"\n[train]\npatience = -1'}, ["a.toml: field 'train.patience'", "greater than or equal to 0"]),
])
def test_a_broken_chain_is_one_line_naming_the_file(tmp_path, files, words):
    for name, text in files.items():
        (tmp_path / name).write_text(text + "\n")
    with pytest.raises(RecipeError) as exc:
        load_recipe(str(tmp_path / "a.toml"))
    message = str(exc.value)
    assert "\n" not in message
    for w in words:
        assert w in message, (w, message)


def test_the_cli_refuses_a_recipe_that_extends_itself_before_any_work(tmp_path):
    (tmp_path / "loop.toml").write_text('extends = "loop.toml"\n')
    res = pipe("collect", "--task", "rod-in-box", "--episodes", "1", "--out", tmp_path / "run",
               "--recipe", tmp_path / "loop.toml")
    assert_user_error(res, "loop.toml", "extends itself")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("text, words", [
    ("[collect]\nepisode = 3", ["[collect]: unknown key 'episode'", "episodes, methods"]),
    ("[collect.planner]\ntimeout = 3", ["[collect.planner]: unknown key 'timeout'", "timeout_s"]),
    ("[rounds]\nround = 3", ["[rounds]: unknown key 'round'", "rounds, explore_band"]),
    ("[train]\nseed = 3", ["[train]: no seed here"]),
    ('[collect]\nmethods = "ours"', ["give a list of methods, e.g. ['ours']"]),
    ('[collect]\nplanner = { timeout_s = "30" }', ["field 'collect.planner.timeout_s': Input should be a valid number (got '30')"]),
    ("[collect]\nepisodes = { rod-in-box = 100000000000000000000000000000 }",
     ["field 'collect.episodes.rod-in-box': Input should be less than or equal to 10000000"]),
    ('[collect]\nepisodes = { rod-in-bax = 1 }', ["field 'collect.episodes.rod-in-bax': unknown task; expected one of "
                                                 "rod-in-box, rod-in-drawer (got 'rod-in-bax'); fix the recipe"]),
    ("[eval]\ntrials = 10000001", ["field 'eval.trials': Input should be less than or equal to 10000000 (got 10000001)"]),
])
def test_a_mistyped_recipe_key_or_value_names_the_key_and_what_is_allowed(tmp_path, text, words):
    (tmp_path / "bad.toml").write_text(text + "\n")
    with pytest.raises(RecipeError) as exc:
        load_recipe(str(tmp_path / "bad.toml"))
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_an_unknown_key_lists_the_keys_of_its_section(tmp_path):
    (tmp_path / "r.toml").write_text("[train]\nhiden = 3\n")
    with pytest.raises(RecipeError) as e:
        load_recipe(str(tmp_path / "r.toml"))
    assert "[train]: unknown key 'hiden'; the keys here are hidden, layers, lr" in str(e.value)
    assert "seed" not in str(e.value).split("the keys here are")[1]  # the top-level seed seeds training
    (tmp_path / "r.toml").write_text("sed = 3\n")
    with pytest.raises(RecipeError) as e:
        load_recipe(str(tmp_path / "r.toml"))
    assert str(e.value).endswith("r.toml: unknown key 'sed'; the keys here are name, seed, collect, augment, train, "
                                 "eval, rounds")


def test_the_methods_an_evaluation_compares_are_unique_but_a_collection_rotation_may_repeat_one(tmp_path):
    (tmp_path / "r.toml").write_text('[collect]\nmethods = ["random-model", "random-model", "simulator-only"]\n')
    assert load_recipe(str(tmp_path / "r.toml")).collect.methods == ("random-model", "random-model", "simulator-only")
    (tmp_path / "r.toml").write_text('[eval]\nmethods = ["ours", "one-queue", "ours"]\n')
    with pytest.raises(RecipeError, match="field 'eval.methods': 'ours' is given more than once"):
        load_recipe(str(tmp_path / "r.toml"))


def test_an_extends_chain_may_be_as_long_as_max_extends_and_no_longer(tmp_path):
    from pipeline.recipe import MAX_EXTENDS

    def chain(n: int) -> str:  # r0 extends r1 ... extends r<n - 1>, which extends nothing
        for i in range(n):
            (tmp_path / f"r{i}.toml").write_text(f'extends = "r{i + 1}.toml"\n' if i < n - 1 else "seed = 5\n")
        return str(tmp_path / "r0.toml")

    assert load_recipe(chain(MAX_EXTENDS)).seed == 5  # the file and MAX_EXTENDS - 1 bases
    for p in tmp_path.glob("*.toml"):
        p.unlink()
    with pytest.raises(RecipeError, match=f"more than {MAX_EXTENDS} recipes in its extends chain"):
        load_recipe(chain(MAX_EXTENDS + 1))


def test_a_built_in_name_is_the_built_in_beside_a_folder_of_that_name_and_a_file_of_it_is_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small").mkdir()  # e.g. `cd out` after a reproduction of the small recipe
    assert load_recipe("small") == load_recipe(str(Path(__file__).parents[1] / "datasets" / "small.toml"))
    (tmp_path / "mine").mkdir()
    with pytest.raises(RecipeError, match=r"^recipe 'mine' is a folder: give a TOML file or one of: "):
        load_recipe("mine")
    (tmp_path / "paper").write_text('extends = "small"\nname = "paper"\n[eval]\ntrials = 1\n')  # a file of that name
    assert load_recipe("paper").eval.trials == 1
