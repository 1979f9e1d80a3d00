"""The words of the kitchen: how people name its objects, places and switches, and its verbs.

Shared by the grounders: :func:`normalise` cleans a text, :func:`mentions` finds the things it
names (longest phrase first, so "the counter beside the sink" is not read as "the sink"), and
the verb and adjective tables say what a clause asks for. Every phrase maps to a vocabulary name;
nothing here reads a task.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

from uamcts.domain.vocabulary import OBJECTS, RECEPTACLES

#: extra phrases per object (the vocabulary's own text without "the" is always one)
OBJECT_PHRASES: dict[str, tuple[str, ...]] = {
    "mug": ("mug", "coffee mug", "coffee cup", "tea mug"),
    "bread": ("bread loaf", "loaf of bread", "loaf", "bread"),
    "bread_slice": ("bread slice", "slice of bread", "piece of bread", "slice of the bread",
                    "toast", "slice of the loaf", "slice of loaf") + tuple(
                        f"{piece} {src} the {loaf}" for piece in ("slice", "piece")
                        for src in ("off", "from", "cut from", "cut off") for loaf in ("loaf", "bread")),
    "knife": ("knife", "kitchen knife", "blade"),
    "apple": ("apple",),
    "pan": ("pan", "frying pan", "skillet", "frypan"),
    "bowl": ("bowl",),
    "cup": ("cup", "glass"),
    "tomato": ("tomato",),
    "tomato_slice": ("tomato slice", "slice of tomato", "slice of the tomato", "piece of tomato") + tuple(
        f"{piece} {src} the tomato" for piece in ("slice", "piece")
        for src in ("off", "from", "cut from", "cut off")),
    "sponge": ("sponge",),
}

#: extra phrases per receptacle
RECEPTACLE_PHRASES: dict[str, tuple[str, ...]] = {
    "fridge": ("fridge", "refrigerator", "icebox", "cooler", "frig", "frigo", "ref"),
    "drawer": ("drawer", "kitchen drawer", "cutlery drawer"),
    "sink_basin": ("sink basin", "sink", "basin"),
    "microwave": ("microwave", "microwave oven", "micro wave", "micro"),
    "cabinet": ("cabinet", "cupboard", "countertop cabinet"),
    "trash_can": ("trash can", "trash", "bin", "garbage", "garbage can", "rubbish bin", "waste bin",
                  "dustbin", "rubbish", "trash bin"),
    "dining_table": ("dining table", "table", "kitchen table"),
}

#: the counters, by the fixture they stand beside and the ways people say "beside"
_COUNTER_OF = {"counter_fridge": ("fridge", "refrigerator"), "counter_drawer": ("drawer", "drawers",
               "drawer unit"), "counter_sink": ("sink",), "counter_microwave": ("microwave",),
               "counter_cabinet": ("cabinet", "cupboard")}
_BESIDE = ("beside", "next to", "by", "near", "at", "above", "over", "on", "nearest", "closest to")
for _name, _things in _COUNTER_OF.items():
    RECEPTACLE_PHRASES[_name] = tuple(
        f"{word} {prep}{the} {thing}" for thing in _things for prep in _BESIDE for the in (" the", "")
        for word in ("counter", "countertop", "worktop")) + tuple(
        f"{thing} {word}" for thing in _things for word in ("counter", "countertop", "worktop"))

#: the stove's burners said as a cook says them ("the left eye of the stove") or a sailor
#: ("the port burner")
_BURNER_SIDE_WORDS = {"left": ("left", "port"), "right": ("right", "starboard")}
for _side in ("left", "right"):
    RECEPTACLE_PHRASES[f"burner_{_side}"] = tuple(
        f"{word} {noun}" for word in _BURNER_SIDE_WORDS[_side][1:] for noun in ("burner", "ring", "hob")) + tuple(
        f"{_side}{hand} fire{tail}" for hand in ("", " hand", "-hand")
        for tail in ("", " of the stove", " of the cooker", " on the stove", " on the cooker")) + tuple(
        f"{_side} {eye}{tail}" for eye in ("eye", "eye of the stove", "eye on the stove")
        for tail in ("",)) + tuple(
        f"{pre}{_side}{hand} {noun}" for pre in ("", "stove ", "cooker ")
        for hand in ("", " hand") for noun in ("burner", "hob", "ring", "stove burner",
                                               "cooker ring", "plate")) + tuple(
        f"{_side}{hand} {noun} {prep} the {what}" for hand in ("", " hand")
        for noun in ("burner", "hob", "ring") for prep in ("of", "on") for what in ("stove", "cooker")) + tuple(
        f"{_side}{hand} {pre}{noun}" for pre in ("stove ", "cooker ", "gas ") for hand in ("", " hand")
        for noun in ("burner", "ring", "hob"))

#: appliances, as switched things (the microwave and the burners are receptacles too)
APPLIANCE_PHRASES: dict[str, tuple[str, ...]] = {
    "faucet": ("faucet", "tap", "water", "sink tap", "kitchen tap"),
    "microwave": ("microwave", "micro wave", "micro"),
    "burner_left": ("left burner",),
    "burner_right": ("right burner",),
}
#: a phrase that names several appliances at once
APPLIANCE_GROUPS: dict[str, tuple[str, ...]] = {
    "stove": ("burner_left", "burner_right"),
    "burners": ("burner_left", "burner_right"),
    "hob": ("burner_left", "burner_right"),
    "cooker": ("burner_left", "burner_right"),
    "rings": ("burner_left", "burner_right"),
    "hobs": ("burner_left", "burner_right"),
    "both rings": ("burner_left", "burner_right"),
    "both burners": ("burner_left", "burner_right"),
    "both hobs": ("burner_left", "burner_right"),
    "two burners": ("burner_left", "burner_right"),
    "two rings": ("burner_left", "burner_right"),
    "stovetop": ("burner_left", "burner_right"),
    "cooktop": ("burner_left", "burner_right"),
    # a gas stove's burners, said as the gas ("don't switch on the gas", "both gas burners")
    "gas": ("burner_left", "burner_right"),
    "gas burners": ("burner_left", "burner_right"),
    "gas rings": ("burner_left", "burner_right"),
    "both gas burners": ("burner_left", "burner_right"),
    # a French speaker's "feux": the stove's fires ("the fires too")
    "fires": ("burner_left", "burner_right"),
    "both fires": ("burner_left", "burner_right"),
}

#: places and appliances people keep in kitchens that this kitchen does not have: a request for
#: one is refused ("put the mug in the dishwasher"), where an unknown word after "in" or "on"
#: ("on Friday", "on its own", "in this house") may be anything
ABSENT_PLACES = frozenset(("dishwasher", "oven", "toaster", "kettle", "blender", "freezer", "washing machine",
                           "pantry", "shelf", "window sill", "windowsill", "coffee machine", "air fryer",
                           "grill", "rice cooker", "bookshelf", "larder", "dresser", "sideboard",
                           "island", "breadbin", "bread bin", "fruit bowl", "rack", "dish rack",
                           "draining board", "hob top", "range", "aga", "fryer", "sofa", "bath",
                           "bathroom", "bedroom", "living room", "garage", "garden", "cellar", "attic",
                           "car"))
#: things people keep in kitchens that this kitchen does not have ("put the glasses in the teapot")
ABSENT_OBJECTS = frozenset(("banana", "egg", "eggs", "plate", "plates", "spoon", "fork", "teapot", "cheese",
                            "milk", "orange", "carrot", "onion", "wine glass", "chopping board", "towel",
                            "saucepan", "lid", "cereal", "jar", "tin", "can", "bottle", "kettle", "tray",
                            "colander", "ladle", "spatula", "whisk", "pot", "jug", "teacup", "saucer"))
#: the robot itself: nothing is put in its hand as a goal ("end holding the mug in your hand")
SELF_PLACES = frozenset(("hand", "hands", "arm", "arms", "gripper", "pocket", "mouth", "itself",
                         "themselves", "yourself"))

#: verbs, by what they ask for
VERBS: dict[str, tuple[str, ...]] = {
    "place": ("put", "place", "set", "store", "move", "bring", "leave", "stow", "return", "keep",
              "drop", "carry", "transfer", "stash", "stick", "lay", "pop", "shelve", "serve",
              "deliver", "take", "get", "have", "make", "ensure", "want", "should", "must", "needs",
              "need", "belong", "belongs", "sit", "rest", "load", "hang", "plonk", "park", "shove", "plop",
              "tuck", "lie", "bung", "pose", "position", "secure"),
    "discard": ("throw", "toss", "discard", "dispose", "bin", "trash", "chuck", "ditch", "rid",
                "junk", "scrap", "dump", "86", "yeet"),
    "clean": ("clean", "wash", "rinse", "scrub", "wipe", "cleanse"),
    "heat": ("heat", "warm", "cook", "reheat", "microwave", "nuke", "zap"),
    "cool": ("cool", "chill", "refrigerate", "freeze"),
    "slice": ("slice", "cut", "chop", "dice"),
    "open": ("open",),
    "close": ("close", "shut"),
    "switch": ("turn", "switch", "start", "run", "stop", "light", "ignite", "fire", "kill", "crank"),
    "pickup": ("pick", "grab", "fetch", "hold", "lift"),
    "goto": ("go", "goes", "walk", "head", "navigate", "drive", "wait", "stand", "stay"),
    "clear": ("clear", "empty", "unload"),
}
_VERB_OF = {w: k for k, ws in VERBS.items() for w in ws}
#: inflections: "washed" -> "wash", "slicing" -> "slice", "puts" -> "put"
_IRREGULAR = {"cut": "cut", "put": "put", "set": "set", "left": "leave", "kept": "keep",
              "threw": "throw", "thrown": "throw", "brought": "bring", "took": "take",
              "taken": "take", "shut": "shut", "got": "get", "made": "make", "laid": "lay",
              "froze": "freeze", "frozen": "freeze", "stuck": "stick", "hung": "hang",
              "lying": "lie", "lies": "lie", "lay": "lay", "lit": "light", "held": "hold"}

#: adjectives that ask for a property of the object they qualify
ADJECTIVES: dict[str, str] = {
    "clean": "clean", "cleaned": "clean", "washed": "clean", "rinsed": "clean", "scrubbed": "clean",
    "spotless": "clean",
    "hot": "hot", "warm": "hot", "heated": "hot", "warmed": "hot", "cooked": "hot", "reheated": "hot",
    "cold": "cold", "chilled": "cold", "cool": "cold", "cooled": "cold", "refrigerated": "cold",
    "frozen": "cold",
    "sliced": "sliced", "cut": "sliced", "chopped": "sliced",
}

LOCATIVE = ("into", "inside", "onto", "in", "on", "to", "at", "over", "within", "inside of",
            "on top of", "in to", "on to", "back in", "back on", "back into", "back onto")
SOURCE = ("from", "out of", "off", "off of", "out from", "away from", "outside")

#: words that carry no request of their own
STOPWORDS = frozenset("""
a an the this that these those it its it's them they their there here please kindly could would
you your yours i me my we our us and or but then after afterwards before first next finally later
once when while so as also too just now again of to in on into onto at by for with from out off
up down over away back inside within top some any all every each both one ones thing things item
items stuff is are be been being was were am do does did done have has had can will shall may
might should must need needs let lets go going get got make sure ensure everything nothing
something anything sure ready properly right left side place spot somewhere kitchen robot
yourself eventually ok okay well good nicely carefully already still bit little very really
quickly slowly same other another which what who whom whose where how why time way end state
leaving want wanted like done finished keep before door doors drawers appliances switches
finish finishing end ending please thanks thank cheers whoever someone somebody anyone mess
oh give apart except besides once done worry bother mind could would can kindly whole entire
nice about else till until along together straight directly only
whatsoever possibly perhaps naturally awfully quite rather obliged
um uh uhm er erm hmm hey yeah yep alright including dude man buddy mate bro totally seriously
real honestly basically literally he she him her his hers righto grand
messy rest left leftover remaining used using help thing one ones there'll be

""".split())

NEGATIONS = frozenset(("not", "never", "no", "without", "don't", "dont", "nor"))


@dataclass(frozen=True)
class Mention:
    """A span of the text that names something: kind ``object``, ``receptacle``, ``appliance``,
    ``group`` (several appliances) or ``pronoun``."""

    start: int
    end: int
    kind: str
    name: str


def normalise(text: str) -> str:
    """Lower case, plain quotes and dashes, contractions spelt out, one space between words."""
    t = str(text).lower()
    # a note's lines and bullets ("- mug -> cupboard\n- apple -> fridge") are its sentences
    t = re.sub(r"^\s*(?:[-*\u2022]|\d+[.)])\s+", "", t)
    t = re.sub(r"\s*\n\s*(?:[-*\u2022]\s+|\d+[.)]\s+)?", ". ", t.strip())
    t = (t.replace("\u2019", "'").replace("\u2018", "'").replace("\u201c", '"')
         .replace("\u201d", '"').replace("\u2013", " ").replace("\u2014", " "))
    t = re.sub(r"\bcan't\b", "can not", t)
    t = re.sub(r"\bwon't\b", "will not", t)
    t = re.sub(r"n't\b", " not", t)
    # "the tap's running" is "the tap is running"; "the fridge's door" is the fridge door
    t = re.sub(r"'s been\b", " has been", t)
    t = re.sub(r"'s\b(?= (?:running|on|off|open|opened|closed|shut|still|in|inside|dirty|sitting|"
               r"lying|standing|hanging|gone|got|all|not|fine|empty|full|already|now|just|going|"
               r"out|back|ready|done|past|over|there|here|too|so|very|stale|mushy|dripping|humming|"
               r"burning|a|the)\b)", " is", t)
    t = re.sub(r"'s\b", "", t)
    t = re.sub(r"'(ll|re|ve|d|m)\b", "", t)
    # a note's shorthand: "mug -> microwave", "cup + apple", "bowl & cup", "pls"
    t = re.sub(r"\s*(->|=>|-->|→)\s*", " into ", t)
    t = t.replace("+", " and ").replace("&", " and ")
    t = re.sub(r"\bpls\b|\bplz\b", "please", t)
    # a phone's shorthand: "wash the mug n put it away", "w the knife", "u", "ur"
    t = re.sub(r"\bn\b", "and", t)
    t = re.sub(r"\bw\b(?=\s+(?:the|a|an|it|that|this|my|your)\b)", "with", t)
    t = re.sub(r"\bu\b", "you", t)
    t = re.sub(r"\bur\b", "your", t)
    t = re.sub(r"\br\b", "are", t)
    t = re.sub(r"\bincl\b\.?", "including", t)
    t = re.sub(r"\bty\b|\bthnx\b|\btnx\b", "thanks", t)
    t = re.sub(r"\b(everything|anything|nothing|something)s\b", r"\1", t)
    t = re.sub(r"\b(every|any|no|some)thin\b", r"\1thing", t)
    # a spec's separators: "apple: fridge | mug: table", "MUG [clean]", "{all: closed}", "a/b"
    t = t.replace("|", ";")
    t = re.sub(r"[\[\]{}]", " , ", t)
    t = re.sub(r"(?<=[a-z])/(?=[a-z])", " and ", t)
    t = re.sub(r"\b(doors?|drawers?|appliances?|switches|burners|everything else|everything|all doors)\s*:\s*",
               r"\1 ", t)
    t = re.sub(r"(^|[;,]\s*)(?:state|status|place|location|position|condition|where)\s*:\s*", r"\1 ", t)
    t = re.sub(r"\b([a-z]+)\s*[:=]\s*(open|closed|shut|on|off|running|going)\b", r"\1 \2", t)
    t = re.sub(r"\bpower(?:ed)?\s*:?\s*(?:down|off)\b|\bpower(?:ed)? (?:it all |everything )?(?:down|off)\b",
               " everything off ", t)
    t = re.sub(r"\b(are|is|be|been) powered (?:down|off)\b", r"\1 switched off", t)
    t = re.sub(r"\bta\b(?=\s*[.!]?\s*$)", "thanks", t)
    t = re.sub(r"[^a-z0-9.,;:!?()\s-]", " ", t)
    t = t.replace("-", " ")
    return " ".join(t.split())


def stem(word: str) -> str:
    """The verb form of the tables: washed -> wash, slicing -> slice, puts -> put."""
    if word in _IRREGULAR:
        return _IRREGULAR[word]
    if word in _VERB_OF or word in ADJECTIVES:
        return word
    for suffix, repl in (("ing", ""), ("ing", "e"), ("ed", ""), ("ed", "e"), ("d", ""), ("es", ""),
                         ("s", "")):
        if word.endswith(suffix) and len(word) > len(suffix) + 2:
            base = word[: -len(suffix)] + repl
            if base in _VERB_OF:
                return base
            if len(base) > 2 and base[-1] == base[-2] and base[:-1] in _VERB_OF:  # chopped
                return base[:-1]
    return word


def verb_kind(word: str) -> str | None:
    return _VERB_OF.get(stem(word))


def _table(specs, extra: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    out = {}
    for s in specs:
        base = s.text.removeprefix("the ")
        out[s.name] = tuple(dict.fromkeys(extra.get(s.name, ()) + (base,)))
    return out


#: what is left of a thing cut: the loaf or the tomato itself ("the rest of it" too)
REST_PRONOUNS = ("the rest", "what is left", "the remainder", "the leftover", "the leftovers",
                 "what remains")


@lru_cache(maxsize=1)
def _patterns() -> list[tuple[re.Pattern, str, str]]:
    pats: list[tuple[str, str, str]] = []
    for name, phrases in _table(OBJECTS, OBJECT_PHRASES).items():
        pats += [(p, "object", name) for p in phrases]
    for name, phrases in _table(RECEPTACLES, RECEPTACLE_PHRASES).items():
        pats += [(p, "receptacle", name) for p in phrases]
    for name, phrases in APPLIANCE_PHRASES.items():
        pats += [(p, "appliance", name) for p in phrases]
    for p in APPLIANCE_GROUPS:
        pats.append((p, "group", p))
    for p in ("the thing you cut", "the thing you sliced", "the one you cut", "the piece you cut",
              "what you cut", "the slice", "a slice", "the slices", "one slice", "a piece",
              "the piece", "that slice", "this slice", "that piece", "the cut piece",
              "it", "them", "both", "both of them", "them both", "those", "the same", "that one",
              "this one", "both of those", "all of them", "in there", "into it",
              "inside it", "in it", "on it", "on there", "onto it", "there", "each",
              "each of them", "the rest of it", "the same slice", "that same slice",
              "the same piece", "that same piece", "this same slice") + REST_PRONOUNS:
        pats.append((p, "pronoun", p))
    for p in ("door", "the door", "its door", "that door", "the doors", "both doors"):
        pats.append((p, "door", p))
    for p in ("that burner", "the burner", "this burner", "that hob", "the hob", "this hob",
              "the same burner", "that ring", "the ring", "that one burner", "burner", "hob"):
        pats.append((p, "burner", p))
    pats = [(normalise(p), kind, name) for p, kind, name in pats]
    pats.sort(key=lambda x: -len(x[0]))
    # nouns may be plural; pronouns are what they are ("its" is no "it")
    # "the rest" alone is what is left of a thing cut; "the rest of the tomato" names it
    return [(re.compile(r"\b" + re.escape(p) + (r"\b" if kind in ("pronoun", "door") else
                                                r"(?:e?s)?\b") + (r"(?!\s+of\b)" if name in REST_PRONOUNS
                                                                   else "")), kind, name)
            for p, kind, name in pats]


def mentions(text: str) -> list[Mention]:
    """Non-overlapping mentions in ``text`` (already normalised), longest phrases first, sorted by
    position. A phrase that names a receptacle and an appliance (the microwave, a burner) is
    returned as the receptacle: the clause's verb decides which it is."""
    taken = [False] * (len(text) + 1)
    found: list[Mention] = []
    for pat, kind, name in _patterns():
        for m in pat.finditer(text):
            if any(taken[m.start():m.end()]):
                continue
            for i in range(m.start(), m.end()):
                taken[i] = True
            found.append(Mention(m.start(), m.end(), kind, name))
    found.sort(key=lambda m: m.start)
    return found


__all__ = ["ABSENT_OBJECTS", "ABSENT_PLACES", "ADJECTIVES", "APPLIANCE_GROUPS", "LOCATIVE", "Mention", "NEGATIONS", "REST_PRONOUNS", "SOURCE",
           "SELF_PLACES", "STOPWORDS", "VERBS", "mentions", "normalise", "stem", "verb_kind"]
