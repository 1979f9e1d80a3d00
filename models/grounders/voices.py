"""Training texts in people's own voices: the development sets' sentences with their objects and
places renamed, so that the ``hf`` grounder learns how people say a task without ever seeing a
goal of T1-T5 or of the unseen suite.

The generated phrasings of :mod:`uamcts.models.grounders.train_hf` come from hand-written
templates; a model trained on them alone reads templates. The rewordings of the development sets
(``domain/suites/``, written by hand in many voices) carry what templates lack: relayed speech,
stories, specs, asides, a child's words. Their goals, though, are T1-T5's and the suite's, which
no training data may hold. :func:`transplant` renames, consistently over a whole text, the
objects (and some of the places) it names, by a bijection that keeps every property the goal asks
possible (a washed thing stays a washable thing; a loaf and its slice go together), and renames
the goal's literals the same way. A renamed goal equal to T1-T5's or a suite task's is dropped
(:func:`uamcts.models.grounders.train_hf.forbidden_goals`), so the identity never survives.

What is left as it is, because renaming it would change what the words mean: the microwave and
the burners (heating and switching), the trash can ("throw away" means the bin), the sink
(washing), the fridge where the text speaks of cold, and the knife where a slice is cut. A
renamed text is kept only where the lexicon finds in it exactly the renamed things
(:func:`uamcts.models.grounders.lexicon.mentions`), so a phrase the renaming broke is dropped, not
taught.

Which sets are sources is the caller's choice (``train_hf --voice-sets``); a set used here is
development data from then on, and the adapter's header records the sets.

A second source was written for training alone (``train_hf --written``): the corpus
``domain/suites/training/written.json``, texts that people of sixteen voices no evaluation set uses
wrote for goals drawn by :func:`uamcts.models.grounders.train_hf.sample_goal` (never an evaluated
one: :func:`written_sources` refuses the corpus if one is), with texts to refuse in the same voices.
Its texts are trained on as written and renamed like the sets' texts.
"""

from __future__ import annotations

import json
import random
import re
from collections.abc import Sequence
from typing import Any

from uamcts.domain.goals import TIDY_WORD, format_goal, goal_key, parse_goal
from uamcts.domain.suites import SUITES_DIR
from uamcts.domain.vocabulary import OBJECTS, object_spec
from uamcts.errors import ConfigError

#: texts written for training only, for drawn goals, in voices no evaluation set uses
WRITTEN_CORPUS = SUITES_DIR / "training" / "written.json"

#: objects that rename among themselves; a sliceable loaf and its slice move as one family
_FAMILIES = {"bread": ("bread", "bread_slice"), "tomato": ("tomato", "tomato_slice")}
#: places that rename among themselves (doors with nothing special; the counters and the table)
_PLACE_CLASSES = (("fridge", "drawer", "cabinet"),
                  ("dining_table", "counter_fridge", "counter_drawer", "counter_sink",
                   "counter_microwave", "counter_cabinet"))
_COLD_WORDS = re.compile(r"\b(cold|cool|chill|ice|icy|freez|frost|fresh)", re.I)
_PROPS = ("clean", "hot", "cold", "sliced")

#: how a renamed thing is written (the first is the plain name)
OBJECT_WORDS = {
    "mug": ("mug", "coffee mug"), "bread": ("loaf", "bread", "loaf of bread"),
    "bread_slice": ("slice of bread", "bread slice"), "knife": ("knife",), "apple": ("apple",),
    "pan": ("pan", "frying pan"), "bowl": ("bowl",), "cup": ("cup", "glass"),
    "tomato": ("tomato",), "tomato_slice": ("slice of tomato", "tomato slice"), "sponge": ("sponge",),
}
PLACE_WORDS = {
    "fridge": ("fridge", "refrigerator"), "drawer": ("drawer",), "cabinet": ("cupboard", "cabinet"),
    "dining_table": ("dining table", "table"), "counter_fridge": ("counter by the fridge",),
    "counter_drawer": ("counter above the drawer",), "counter_sink": ("counter next to the sink",),
    "counter_microwave": ("counter beside the microwave",),
    "counter_cabinet": ("counter by the cupboard",),
}


def _asked(goal) -> dict[str, set[str]]:
    """Each object's properties the goal asks for (true or false)."""
    out: dict[str, set[str]] = {}
    for lit in tuple(goal.true) + tuple(goal.false):
        pred, args = lit.split("(", 1)
        if pred in _PROPS:
            out.setdefault(args.rstrip(")"), set()).add(pred)
    return out


def _can(obj: str, props: set[str]) -> bool:
    s = object_spec(obj)
    return all({"clean": s.cleanable, "hot": s.heatable, "cold": s.coolable,
                "sliced": s.sliceable}[p] for p in props)


def draw_mapping(rng: random.Random, goal, text: str, keep: set[str] = frozenset()) -> dict[str, str]:
    """A renaming of objects and places for ``text`` whose goal is ``goal`` (see the module):
    a bijection on each class, identity where renaming would change what the words mean and on
    ``keep``."""
    asked = _asked(goal)
    true, false = goal_key(goal)
    named = set()
    for lit in tuple(true) + tuple(false):
        named |= set(lit.split("(", 1)[1].rstrip(")").split(","))
    has_slice = any(n.endswith("_slice") for n in named)
    mapping: dict[str, str] = {}
    # families first: the loaf and the tomato swap, with their slices
    if rng.random() < 0.5 and not keep & {*_FAMILIES["bread"], *_FAMILIES["tomato"]}:
        for a, b in zip(_FAMILIES["bread"], _FAMILIES["tomato"]):
            if _can(b, asked.get(a, set())) and _can(a, asked.get(b, set())):
                mapping[a], mapping[b] = b, a
    movable = [o.name for o in OBJECTS if o.name not in ("bread", "bread_slice", "tomato", "tomato_slice")
               and not o.distractor and not (has_slice and o.is_knife) and o.name not in keep]
    # a random bijection of the movable objects that keeps every asked property possible
    for _ in range(20):
        perm = movable[:]
        rng.shuffle(perm)
        cand = dict(zip(movable, perm))
        if all(_can(cand[o], asked.get(o, set())) for o in movable):
            mapping.update(cand)
            break
    cold_talk = bool(_COLD_WORDS.search(text))
    for cls in _PLACE_CLASSES:
        pool = [p for p in cls if not (p == "fridge" and cold_talk) and p not in keep]
        if "fridge" in cls and any(p in asked.get(o, set()) for o in asked for p in ("hot", "cold")):
            pool = [p for p in pool if p != "fridge"]  # the fridge cools what is in it
        perm = pool[:]
        rng.shuffle(perm)
        mapping.update(dict(zip(pool, perm)))
    return {k: v for k, v in mapping.items() if k != v}


def _goal_things(literals: Sequence[str]) -> set[str]:
    return {a for lit in literals if "(" in lit for a in lit.split("(", 1)[1].rstrip(")").split(",")}


def rename_literal(lit: str, mapping: dict[str, str]) -> str:
    if lit == TIDY_WORD:
        return lit
    neg = lit.startswith("not ")
    body = lit[4:] if neg else lit
    pred, args = body.split("(", 1)
    args = ",".join(mapping.get(a, a) for a in args.rstrip(")").split(","))
    return f"{'not ' if neg else ''}{pred}({args})"


def _fix_articles(text: str) -> str:
    """``a apple`` -> ``an apple``, ``an mug`` -> ``a mug`` (after a renaming)."""
    def fix(m):
        art, word = m.group(1), m.group(2)
        want = "an" if word[0].lower() in "aeiou" else "a"
        if art.lower() == want:
            return m.group(0)
        want = want.capitalize() if art[0].isupper() else want
        return f"{want} {word}"
    return re.sub(r"\b(an|a|An|A) ([A-Za-z]+)", fix, text)


def _things(text: str) -> list[tuple[str, str]]:
    from uamcts.models.grounders.lexicon import mentions

    return [(m.kind, m.name) for m in mentions(text.lower()) if m.kind in ("object", "receptacle")]


def transplant(text: str, mapping: dict[str, str], rng: random.Random) -> str | None:
    """``text`` with every mention of a renamed object or place rewritten, or None where the
    lexicon does not find exactly the renamed things in the result."""
    from uamcts.models.grounders.lexicon import mentions

    low = text.lower()
    if len(low) != len(text):
        return None
    found = [m for m in mentions(low) if m.kind in ("object", "receptacle")]
    pieces, last, changed = [], 0, False
    words_of: dict[str, str] = {}
    for m in found:
        new = mapping.get(m.name)
        if new is None:
            continue
        table = OBJECT_WORDS if m.kind == "object" else PLACE_WORDS
        if new not in table:
            return None
        word = words_of.setdefault(new, rng.choice(table[new]))
        original = text[m.start:m.end]
        if original[:1].isupper():
            word = word[0].upper() + word[1:]
        pieces += [text[last:m.start], word]
        last = m.end
        changed = True
    if not changed:
        return None
    out = _fix_articles("".join(pieces) + text[last:])
    expected = [(m.kind, mapping.get(m.name, m.name)) for m in found]
    if _things(out) != expected:
        return None
    return out


def answer_order(goal, text: str) -> list[str]:
    """The goal's literals in the order an answer writes them: each object's properties, then its
    place, objects in the order the text first names them; then the doors and switches; ``tidy``
    last."""
    from uamcts.domain.goals import object_goals
    from uamcts.models.grounders.lexicon import mentions

    first: dict[str, int] = {}
    for m in mentions(text.lower()):
        if m.kind == "object":
            first.setdefault(m.name, m.start)
            spec = object_spec(m.name)
            if spec.sliceable:
                for o in OBJECTS:
                    if o.slice_of == m.name:
                        first.setdefault(o.name, m.start)
    lits = [x.strip() for x in format_goal(goal).split(", ")]
    ogs = sorted(object_goals(goal), key=lambda og: first.get(og.obj, 10 ** 6))
    ordered: list[str] = []
    for og in ogs:
        own = [x for x in lits if re.search(rf"\({og.obj}[,)]", x)]
        ordered += [x for x in own if not x.startswith(("in(", "on("))] + \
                   [x for x in own if x.startswith(("in(", "on("))]
    rest = [x for x in lits if x not in ordered and x != TIDY_WORD]
    return ordered + rest + ([TIDY_WORD] if TIDY_WORD in lits else [])


def source_texts(sets: Sequence[str]) -> list[tuple[str, Any]]:
    """(text, true goal) of every canonical instruction and every rewording of ``sets``
    (:data:`uamcts.models.grounders.evaluation.SET_NAMES`)."""
    from uamcts.models.grounders.evaluation import check_sets, set_of, task_texts

    check_sets(sets)
    return [(r["text"], r["task"].goal) for r in task_texts()
            if r["kind"] == "canonical" or set_of(r) in sets]


def refused_sources(sets: Sequence[str]) -> list[str]:
    """The texts to refuse of ``sets``, as written (a long text's seed repeated as its test does)."""
    from uamcts.models.grounders.evaluation import check_sets, refused_texts, set_of

    check_sets(sets)
    return [r["text"] for r in refused_texts() if set_of(r) in sets and len(r["text"]) <= 2000]


def _written_corpus(path=None) -> dict[str, Any]:
    return json.loads((path or WRITTEN_CORPUS).read_text())


def written_sources(path=None) -> list[tuple[str, Any]]:
    """(text, goal) of every text of the written training corpus; a ConfigError where a goal does
    not parse or is an evaluated one (T1-T5's or a suite task's)."""
    from uamcts.models.grounders.train_hf import forbidden_goals

    bad = forbidden_goals()
    out = []
    for i, row in enumerate(_written_corpus(path)["texts"]):
        try:
            goal = parse_goal(row["goal"])
        except Exception as e:  # noqa: BLE001 - named with its row
            raise ConfigError(f"written corpus row {i}: goal {row['goal']!r} does not parse: {e}") from e
        if goal_key(goal) in bad:
            raise ConfigError(f"written corpus row {i}: goal {row['goal']!r} is an evaluated task's goal")
        out.append((row["text"], goal))
    return out


def written_refusals(path=None) -> list[str]:
    """The texts to refuse of the written training corpus."""
    return [r["text"] for r in _written_corpus(path)["refused"]]


def voice_examples(sets: Sequence[str], per_text: int = 6, seed: int = 0,
                   refused_copies: int = 2, written: bool = False) -> list[tuple[str, list[str]]]:
    """(instruction, answer literals) pairs: each source text of ``sets`` renamed up to
    ``per_text`` ways (distinct goals, none forbidden), and each text to refuse ``refused_copies``
    times with the answer ``not understood``. ``written``: the written corpus's texts too, each
    once as written and renamed like the sets' texts, and its refusals."""
    from uamcts.models.grounders.hf import NOT_UNDERSTOOD
    from uamcts.models.grounders.train_hf import forbidden_goals

    rng = random.Random(seed)
    bad = forbidden_goals()
    out: list[tuple[str, list[str]]] = []
    sources = source_texts(sets)
    if written:
        own = written_sources()
        out += [(text, answer_order(goal, text)) for text, goal in own]
        sources += own
    for text, goal in sources:
        literals = [x.strip() for x in format_goal(goal).split(", ")]
        # a goal's thing the lexicon does not find in the text ("the work plate by the
        # microwave") would be renamed in the answer and not in the text: it keeps its name
        found = {name for _kind, name in _things(text)}
        keep = {x for x in _goal_things(literals) if x not in found}
        seen = set()
        for _ in range(per_text * 4):
            if len(seen) >= per_text:
                break
            mapping = draw_mapping(rng, goal, text, keep=keep)
            lits = [rename_literal(x, mapping) for x in literals]
            try:
                new_goal = parse_goal(lits)
            except Exception:  # noqa: BLE001 - a renaming the domain refuses: draw again
                continue
            key = goal_key(new_goal)
            if key in bad or key in seen:
                continue
            new_text = transplant(text, mapping, rng)
            if new_text is None:
                continue
            seen.add(key)
            out.append((new_text, answer_order(new_goal, new_text)))
    refusals = refused_sources(sets) + (written_refusals() if written else [])
    for text in refusals:
        out += [(text, [NOT_UNDERSTOOD])] * refused_copies
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="print renamed training texts")
    ap.add_argument("--sets", default="dev")
    ap.add_argument("--show", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--written", action="store_true", help="the written training corpus too")
    a = ap.parse_args(argv)
    ex = voice_examples([x for x in a.sets.split(",") if x], seed=a.seed, written=a.written)
    print(len(ex), "examples")
    random.Random(a.seed).shuffle(ex)
    for t, lits in ex[:a.show]:
        print(json.dumps(t), "=>", ", ".join(lits))
    return 0


__all__ = ["WRITTEN_CORPUS", "answer_order", "draw_mapping", "refused_sources", "rename_literal",
           "source_texts", "transplant", "voice_examples", "written_refusals", "written_sources"]


if __name__ == "__main__":
    raise SystemExit(main())
