"""The training texts renamed from people's own sentences (uamcts.models.grounders.voices)."""

import random

import pytest

from uamcts.domain.goals import goal_key, parse_goal
from uamcts.models.grounders import voices
from uamcts.models.grounders.lexicon import mentions


def _things(text):
    return [(m.kind, m.name) for m in mentions(text.lower()) if m.kind in ("object", "receptacle")]


def test_a_renaming_rewrites_every_mention_and_the_goal_alike():
    text = "My mug's filthy, so wash it and put the Mug in the cupboard, and the apple in the drawer."
    mapping = {"mug": "cup", "cup": "mug", "apple": "tomato", "tomato": "apple", "cabinet": "fridge",
               "fridge": "cabinet"}
    out = voices.transplant(text, mapping, random.Random(0))
    assert out is not None
    assert "mug" not in out.lower() and "apple" not in out
    assert "Cup" in out or "Glass" in out  # the capital kept
    assert [n for _k, n in _things(out)] == ["cup", "cup", "fridge", "tomato", "drawer"]
    lits = [voices.rename_literal(x, mapping) for x in ("clean(mug)", "in(mug,cabinet)", "in(apple,drawer)")]
    assert lits == ["clean(cup)", "in(cup,fridge)", "in(tomato,drawer)"]


def test_articles_follow_the_new_word():
    out = voices.transplant("Grab an apple and put it in the fridge.", {"apple": "mug", "mug": "apple"},
                            random.Random(0))
    assert out is not None and out.startswith("Grab a ")


def test_a_text_without_a_renamed_thing_is_not_a_new_example():
    assert voices.transplant("Put the apple in the fridge.", {"bowl": "cup", "cup": "bowl"},
                             random.Random(0)) is None


@pytest.mark.parametrize("seed", range(40))
def test_a_drawn_renaming_keeps_the_goal_possible(seed):
    goal = parse_goal(["clean(mug)", "in(mug,cabinet)", "hot(apple)", "on(apple,dining_table)", "tidy"])
    mapping = voices.draw_mapping(random.Random(seed), goal, "wash the mug, heat the apple")
    lits = [voices.rename_literal(x, mapping) for x in
            ("clean(mug)", "in(mug,cabinet)", "hot(apple)", "on(apple,dining_table)", "tidy")]
    renamed = parse_goal(lits)  # raises on a property the object does not have
    assert "in(" in lits[1] and "on(" in lits[3]  # a container stays a container, a surface a surface
    assert "fridge" not in lits[1]  # the fridge would cool what was asked hot: it is not drawn here
    assert set(mapping) == set(mapping.values())  # a bijection
    assert goal_key(renamed)[1] == goal_key(goal)[1]  # tidy is tidy


def test_the_knife_stays_where_a_slice_is_cut_and_the_fridge_where_cold_is_spoken_of():
    goal = parse_goal(["in(bread_slice,fridge)", "in(knife,sink_basin)", "tidy"])
    for seed in range(30):
        m = voices.draw_mapping(random.Random(seed), goal, "cut a slice, keep it cold in the fridge")
        assert "knife" not in m and "fridge" not in m
        assert m.get("bread", "bread") in ("bread", "tomato")
        assert (m.get("bread") == "tomato") == (m.get("bread_slice") == "tomato_slice")
        assert "sink_basin" not in m and "trash_can" not in m and "microwave" not in m


def test_an_answer_names_the_objects_in_the_order_the_text_does():
    goal = parse_goal(["clean(mug)", "in(mug,cabinet)", "in(apple,fridge)", "tidy"])
    order = voices.answer_order(goal, "Apple in the fridge first, then wash the mug and put it away.")
    assert order == ["in(apple,fridge)", "clean(mug)", "in(mug,cabinet)", "tidy"]
    assert goal_key(parse_goal(order)) == goal_key(goal)


def test_voice_examples_never_hold_a_goal_of_table1_or_the_suite(monkeypatch):
    from uamcts.domain.tasks import TASKS
    from uamcts.models.grounders.hf import NOT_UNDERSTOOD
    from uamcts.models.grounders.train_hf import forbidden_goals

    t1 = next(t for t in TASKS if t.id == "T1")
    texts = [("Give my mug a wash and pop it in the microwave; shut every door and switch it all off.",
              t1.goal)]
    monkeypatch.setattr(voices, "source_texts", lambda sets: texts)
    monkeypatch.setattr(voices, "refused_sources", lambda sets: ["flibber the wonkle"])
    ex = voices.voice_examples(["dev"], per_text=4, seed=3, refused_copies=2)
    renamed = [(t, lits) for t, lits in ex if lits != [NOT_UNDERSTOOD]]
    assert 1 <= len(renamed) <= 4
    keys = {goal_key(parse_goal(lits)) for _t, lits in renamed}
    assert len(keys) == len(renamed) and not keys & forbidden_goals()
    assert ex.count(("flibber the wonkle", [NOT_UNDERSTOOD])) == 2
    for t, lits in renamed:
        obj = lits[0].split("(")[1].split(")")[0]  # clean(<the renamed mug>)
        assert obj != "mug" and obj in [n for _k, n in _things(t)]


def test_unknown_source_sets_are_refused():
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError, match="test99"):
        voices.source_texts(["test99"])


def _corpus(tmp_path, texts, refused=()):
    import json

    p = tmp_path / "written.json"
    p.write_text(json.dumps({"texts": texts, "refused": [{"text": t, "why": "nonsense"} for t in refused]}))
    return p


def test_the_written_corpus_refuses_an_evaluated_goal_and_a_goal_that_does_not_parse(tmp_path):
    from uamcts.errors import ConfigError

    ok = {"goal": "in(apple,fridge), on(cup,dining_table)", "voice": "x", "text": "apple in the fridge, cup on the table"}
    assert len(voices.written_sources(_corpus(tmp_path, [ok]))) == 1
    t4 = {"goal": "in(apple,trash_can), tidy", "voice": "x", "text": "bin the apple and tidy up"}
    with pytest.raises(ConfigError, match="row 1: .*evaluated task"):
        voices.written_sources(_corpus(tmp_path, [ok, t4]))
    bad = {"goal": "in(apple,moon)", "voice": "x", "text": "apple to the moon"}
    with pytest.raises(ConfigError, match="row 0: .*does not parse"):
        voices.written_sources(_corpus(tmp_path, [bad]))


def test_written_texts_are_trained_on_as_written_and_renamed(tmp_path, monkeypatch):
    from uamcts.models.grounders.hf import NOT_UNDERSTOOD

    text = "ok so the apple goes in the fridge and the cup on the table, ta"
    goal = parse_goal(["in(apple,fridge)", "on(cup,dining_table)"])
    path = _corpus(tmp_path, [{"goal": "in(apple,fridge), on(cup,dining_table)", "voice": "x", "text": text}],
                   refused=["blorp snizzle"])
    monkeypatch.setattr(voices, "WRITTEN_CORPUS", path)
    monkeypatch.setattr(voices, "source_texts", lambda sets: [])  # the canonical texts are sources
    monkeypatch.setattr(voices, "refused_sources", lambda sets: [])
    ex = voices.voice_examples([], per_text=3, seed=1, refused_copies=2, written=True)
    assert ex[0] == (text, ["in(apple,fridge)", "on(cup,dining_table)"])
    renamed = [(t, lits) for t, lits in ex[1:] if lits != [NOT_UNDERSTOOD]]
    assert 1 <= len(renamed) <= 3
    assert all(goal_key(parse_goal(lits)) != goal_key(goal) and t != text for t, lits in renamed)
    assert ex.count(("blorp snizzle", [NOT_UNDERSTOOD])) == 2
    assert voices.voice_examples([], written=False) == []


def test_the_shipped_written_corpus_holds_no_evaluated_goal_nor_a_text_twice():
    import json

    corpus = json.loads(voices.WRITTEN_CORPUS.read_text())
    sources = voices.written_sources()  # raises on an evaluated or unparsable goal
    assert len(sources) == len(corpus["texts"]) >= 400
    assert len({r["voice"] for r in corpus["texts"]}) >= 16
    assert len(corpus["refused"]) >= 60
    assert len({t for t, _g in sources}) == len(sources)  # no text twice


def test_a_goal_thing_the_lexicon_does_not_find_keeps_its_name(monkeypatch):
    from uamcts.models.grounders.hf import NOT_UNDERSTOOD

    text = "Put the mug on the work plate next to the microwave and the apple on the table."
    goal = parse_goal(["on(mug,counter_microwave)", "on(apple,dining_table)"])
    assert "counter_microwave" not in [n for _k, n in _things(text)]  # the lexicon reads "microwave"
    monkeypatch.setattr(voices, "source_texts", lambda sets: [(text, goal)])
    monkeypatch.setattr(voices, "refused_sources", lambda sets: [])
    ex = [(t, lits) for t, lits in voices.voice_examples(["dev"], per_text=6, seed=0) if lits != [NOT_UNDERSTOOD]]
    assert len(ex) >= 3
    for t, lits in ex:
        assert "work plate next to the microwave" in t
        assert any(x.endswith(",counter_microwave)") for x in lits)
        assert "counter_microwave" not in [n for _k, n in _things(t)]
