"""The ``rules`` grounder: a small semantic parser of kitchen instructions.

It reads an instruction clause by clause and writes down what each clause asks to be true at the
end.

* **Framing** is set aside before anything is read (:func:`plain_request`, in
  :mod:`~uamcts.models.grounders.phrasing`): politeness and hedges
  ("would you be so kind as to", "if you don't mind", "I'd be grateful if you could"), thanks,
  step numbers and "lastly"; "give the mug a good wash" is "wash the mug", "see that" is "make
  sure". **Typos** (:func:`correct_typos`): a word not known, where a noun stands, one edit from
  exactly one of the kitchen's nouns, is read as that noun ("the frige") at 0.7 confidence each.
* **Tidiness** first: "leave every door closed and everything switched off", "tidy up", "doors
  shut, appliances off", "nothing open or on" add the tidiness literals (doors, switches or both);
  said with an exception ("every *other* door", "everything *else* off", "apart from that
  burner"), a door or switch the instruction explicitly wants open or on is left out of them.
* **Clauses** are split at sentence ends, commas and the words that order steps ("then",
  "before", "once", ...), and at an "and" that does not join two things ("put the cup *and* the
  bowl in the cabinet" is one clause; "wash the mug *and* put it away" two).
* **Verbs** say what kind of request a clause is (place, throw away, clean, heat, cool, slice,
  open, close, switch on/off, go to); **adjectives** before a thing ("a clean mug") or after it
  ("the apple should be cold", "the mug heated") ask for its properties; "not" before one asks
  for its absence.
* **Roles** come from prepositions: a place after in/on/into/onto/to is a target, one after
  from/out of/off is where something comes from. In a clause naming several things and places
  ("the mug in the sink and the cup in the cabinet") each thing goes to the place named after it.
  A receptacle where an object should be, or an object where a place should be, makes the
  request impossible, and so does a property the object cannot have.
* **Telegraphic and spread-out requests**: a clause without a verb continues the one before
  ("..., the bread in the cabinet"); a clause naming only things ("Mug:") or only a place
  ("into the microwave") or only a property ("washed") completes the things named last; a place
  alone before a colon ("Dining table: a hot bowl and a clean cup") is where the verbless
  clauses of that sentence put their things.
* **Pronouns** ("it", "them both", "the slice", "the thing you cut", "that burner", "in there")
  refer to the last objects, the slice of the loaf last cut, the last burner, the last place
  named.
* **Means and ends**: "open the fridge" in a longer instruction is a step towards something
  else, not a condition on the end state; "leave the fridge open" or "don't shut the drawer" is
  one, and so is "close the fridge". Switching on is an end ("turn that burner on") unless it
  only serves a change the instruction asks for (the faucet for washing, a heater for heating)
  and is not said to stay on.
* **Quantifiers**: "everything on the dining table" names the objects the observation shows
  there (no observation: the request is ambiguous); an ambiguous "put away" is forgiven when the
  things are placed explicitly elsewhere in the instruction.

The confidence is 1 for a text every word of which was read, and falls with each word not
understood (0.8 each inside a clause that still asked for something, described the scene or
named nothing in the kitchen; 0.9 each in a greeting or sign-off at either end; 0.35 each in an
imperative that asked for nothing) and with each ambiguity (0.3); 0 when the
text names nothing in the kitchen, asks for something the domain cannot do, or contradicts
itself (a reason says which).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from uamcts.errors import ConfigError
from uamcts.models.grounders.base import GoalGrounder, Grounding, normalise_goal
from uamcts.models.grounders.lexicon import (
    ADJECTIVES,
    APPLIANCE_GROUPS,
    LOCATIVE,
    NEGATIONS,
    REST_PRONOUNS,
    SOURCE,
    STOPWORDS,
    Mention,
    mentions,
    normalise,
    stem,
    verb_kind,
)
from uamcts.models.grounders.phrasing import PARTICLES as _PARTICLES
from uamcts.models.grounders.phrasing import correct_typos, plain_request
from uamcts.domain.goals import TIDY_FALSE, location_fact, make_goal
from uamcts.domain.vocabulary import (
    APPLIANCES,
    FACT_INDEX,
    OBJECTS,
    OPENABLES,
    RECEPTACLES,
    ReceptacleKind,
    object_spec,
    receptacle_spec,
)

_DOORS_FALSE = tuple(f"open({r.name})" for r in OPENABLES)
_OFF_FALSE = tuple(f"is_on({a.name})" for a in APPLIANCES)
_APPLIANCE_NAMES = {a.name for a in APPLIANCES}
_OPENABLE_NAMES = {r.name for r in OPENABLES}
_RECEPTACLE_NAMES = {r.name for r in RECEPTACLES}
_SLICE_OF = {o.slice_of: o.name for o in OBJECTS if o.slice_of}
_LOAF_OF = {v: k for k, v in _SLICE_OF.items()}
#: what switching an appliance on is for: a request for this property makes it a means
_SERVES = {"faucet": "clean", "microwave": "hot", "burner_left": "hot", "burner_right": "hot"}
_BURNERS = ("burner_left", "burner_right")

# -- tidiness ------------------------------------------------------------------------------------
_Q_ONE = r"(?:every(?: other)?|each|any)"
_Q_MANY = r"(?:all(?: of)?(?: the)?(?: other)?|the(?: other)?|all other)"
#: "every door and the drawer", "all the doors and drawers": the drawer said beside the doors
_AND_DRAWER = r"(?: and (?:the |every |each |all the |all |any )?drawers?)?"
_AND_DOOR = r"(?: and (?:the |every |each |all the |all |any )?doors?)?"
_DOORS = rf"(?:doors{_AND_DRAWER}|drawers{_AND_DOOR}|cupboards)"
_DOOR = rf"(?:doors?{_AND_DRAWER}|drawers?{_AND_DOOR}|cupboards?)"
#: every door: "every door", "all the doors", "doors" (a door alone is a particular one)
_ALL_DOORS = rf"(?:{_Q_ONE} {_DOOR}|{_Q_MANY} {_DOORS})"
_OFF_WORDS = (r"(?:everything(?: else)?|all(?: the)? (?:other )?(?:appliances?|switches|burners|"
              r"things|machines|stuff)|(?:the )?other (?:things|appliances|machines)(?: all)?|"
              r"every (?:other |last )?(?:appliance|switch|machine|thing)|anything(?: else)?|all the rest|"
              r"the rest|all(?: else)?|it all|the lot)")
_STATE_VERBS = (r"(?:should |must |need to |have to |ought to |will |are to |to |could |would |can )?(?:be |are |is |"
                r"left |kept |being |stay |remain |end up |ends up |get |stays |remains |has been |"
                r"have been |has been left |have been left )?(?:properly |firmly |securely |all |fully )?")
_LEAVE_NOTHING = (r"(?:do not|never) leave (?:any|a|a single|one) (?:doors?|drawers?) open|"
                  r"(?:do not|never) leave (?:anything|any thing|stuff) (?:open|opened)")
_LEAVE_NOTHING_EITHER = (r"(?:do not|never) leave (?:anything|any thing|stuff|a thing) (?:open|opened) "
                         r"or (?:switched |turned |left )?(?:on|running)")
_LEAVE_NOTHING_ON = (r"(?:or|and|nor) (?:leave )?(?:anything|any thing|any appliance|anything else) "
                     r"(?:left )?(?:switched |turned |left )?(?:on|running)|(?:do not|never) leave "
                     r"(?:anything|any thing|any appliance) (?:switched |turned )?(?:on|running)")
_ALL_SUBJECT = (r"(?:everything|it all|all|the place|the kitchen|the whole kitchen|the lot)"
                r"(?: at all)?(?: is| should be| must be| ends up| will be| left)?")
#: both halves at once: "everything shut and off", "all off and closed", "the place closed up
#: and switched off", "shut and switch everything off", "close everything and switch it off"
_ALL_CLOSED_OFF = (rf"\b{_ALL_SUBJECT} (?:shut|closed)(?: up)? and (?:switched |turned )?off\b|"
                   rf"\b{_ALL_SUBJECT} (?:switched |turned )?off and (?:shut|closed)(?: up)?\b|"
                   r"\b(?:shut|close)(?: up)? and (?:switch|turn) (?:everything|it all|all)(?: else)? "
                   r"off\b|\b(?:shut|close) (?:everything|it all|all)(?: else)?(?: up)? and "
                   r"(?:switch|turn) (?:it|them|everything)(?: all)?(?: else)? off\b")
_TIDY_PATTERNS: tuple[tuple[re.Pattern, tuple[str, ...]], ...] = (
    (re.compile(rf"\b(?:{_LEAVE_NOTHING_EITHER})\b"), TIDY_FALSE),
    (re.compile(rf"\b(?:{_LEAVE_NOTHING})\b"), _DOORS_FALSE),
    (re.compile(rf"\b(?:{_LEAVE_NOTHING_ON})\b"), _OFF_FALSE),
    (re.compile(_ALL_CLOSED_OFF), TIDY_FALSE),
    # "if a door is open shut it, if something is on turn it off"
    (re.compile(r"\bif (?:a|any|one|some) (?:doors?|drawers?)(?: is| are)?(?: still| left)? open,? (?:then )?"
                r"(?:please )?(?:shut|close) (?:it|them)\b"), _DOORS_FALSE),
    (re.compile(r"\bif (?:something|anything|an appliance|any appliance)(?: is| are)?(?: still| left)? "
                r"(?:on|running|switched on),? (?:then )?(?:please )?(?:turn|switch) (?:it|them) off\b"),
     _OFF_FALSE),
    # a kitchen closed for the night: "close down", "shut it all down"
    (re.compile(r"\b(?:close|shut|closing|shutting) (?:it all |everything |the (?:whole )?(?:place|kitchen) )?"
                r"down\b(?!\s+(?:the|a|an|that|this|it|them)\b)"), TIDY_FALSE),
    (re.compile(r"\bnothing (?:but|except|other than|apart from)\b"), _OFF_FALSE),
    (re.compile(r"\b(?:everything|all)(?: else)? (?:except|but|apart from|other than) "
                r"[a-z ]{1,40}? (?:off|switched off|turned off)\b"), _OFF_FALSE),
    (re.compile(r"\btid(?:y|ied|ying)(?: up| the kitchen| everything| things up)?\b|"
                r"\bleave (?:the kitchen|everything|the place) (?:tidy|neat|as you found it)\b|"
                r"\bclean up after (?:yourself|you)\b|\bput everything back in order\b"), TIDY_FALSE),
    (re.compile(rf"\b(?:with |and )?{_ALL_DOORS} (?:all )?{_STATE_VERBS}(?:closed|shut)\b|"
                rf"(?<!both )(?<!fridge )(?<!cupboard )(?<!cabinet )(?<!microwave )(?<!drawer )"
                rf"(?<!refrigerator )\b{_DOORS} (?:all )?{_STATE_VERBS}(?:closed|shut)\b"), _DOORS_FALSE),
    # "neither of those two should be left open" is read as "both ... not" (plain_request)
    (re.compile(rf"(?<!fridge )(?<!cupboard )(?<!cabinet )(?<!microwave )(?<!drawer )(?<!refrigerator )"
                rf"\b(?:{_ALL_DOORS}|(?:the )?(?:other )?{_DOORS}|doors? all) (?:you |please |all )?"
                r"(?:close|shut|closing)(?: (?:it|them))?\b(?! (?:the|a|an)\b)"), _DOORS_FALSE),
    (re.compile(rf"\b{_OFF_WORDS} (?:you |please |all )?(?:switch|turn)(?:ed|ing)? off\b"), _OFF_FALSE),
    # "close everything and switch off": off with nothing named is everything off
    (re.compile(r"\b(?:and |then )(?:switch|turn)(?:ing)? off(?= ?(?:[.,;!?]|please\b|after\b|at the end\b|$))"),
     _OFF_FALSE),
    (re.compile(rf"\b(?:close|closing|shut|shutting)(?: up)? {_ALL_DOORS}\b|"
                r"\b(?:close|closing|shut|shutting) (?:everything(?: else)?|it all|them all|the lot)\b|"
                # "close all and turn off all": "all" with nothing after it is every door
                r"\b(?:close|shut) all(?= ?(?:and\b|[.,;!?]|please\b|$))|"
                r"\b(?:close|shut) up(?: (?:after|behind) (?:yourself|you))?\b(?!\s+(?:the|a|an|that|this|"
                r"it|them)\b)|\b(?:there is|there are|with) (?:not |no )(?:a |any |one )?(?:single )?"
                r"(?:doors?|drawers?)(?: left)? open\b|"
                rf"\bnothing(?: at all| else)? {_STATE_VERBS}(?:left )?open(?:ed)?\b|"
                rf"\bno doors? {_STATE_VERBS}(?:left )?open\b|"
                r"\bnothing (?:should be |is |left )?(?:left )?open(?:ed)? or (?:left )?(?:on|"
                r"running|switched on)\b|\bnot(?:hing)? (?:left )?open or on\b|"
                r"\b(?:anything|nothing) (?:left )?open\b"), _DOORS_FALSE),
    (re.compile(rf"\b{_OFF_WORDS} {_STATE_VERBS}(?:switched|turned) off\b|"
                rf"\b{_OFF_WORDS} {_STATE_VERBS}off\b(?!\s+(?:the|a|an|of|from|that|this)\b)|"
                rf"\b(?:switch|switching|turn|turning|shut|flick|flip) {_OFF_WORDS} off\b|"
                rf"\b(?:switch|switching|turn|turning|shut|kill|killing|flick|flip) off {_OFF_WORDS}\b|"
                rf"\b(?:kill|killing) {_OFF_WORDS}(?: that is (?:on|running))?\b|"
                rf"\bnothing(?: at all| else)? {_STATE_VERBS}(?:left )?(?:on|running|switched on|"
                r"turned on)\b|"
                r"\bnothing (?:should be |is |left )?(?:left )?open(?:ed)? or (?:left )?(?:on|"
                r"running|switched on)\b|\bnot(?:hing)? (?:left )?open or on\b|"
                r"\bappliances? (?:are |all )?(?:off|switched off|turned off)\b|"
                r"\b(?:anything|nothing) (?:left )?(?:on|running)\b|"
                r"\bno (?:appliances?|switch(?:es)?)(?: is| are| should be| left| still| switched| turned)* "
                r"(?:on|running|going)\b"), _OFF_FALSE),
)
_EXCEPTION_RE = re.compile(r"\b(?:other|else|apart from|except|but|besides|rest)\b")
#: "no need to tidy up", "you do not have to tidy anything else": no tidiness asked
_NOT_ASKED_RE = re.compile(r"(?:no need to|do not (?:have|need) to|need not|not necessary to|"
                           r"nothing else needs|do not bother to|no need for)\s*(?:\w+\s+){0,2}$")

# -- clauses -----------------------------------------------------------------------------------------
_SENTENCE_RE = re.compile(r"[.;!?]")
_PIECE_RE = re.compile(
    r"[,:]|\band then\b|\band after that\b|\bthen\b|\bafter that\b|\bafterwards\b|"
    r"\bfinally\b|\bfirst(?:ly)?\b|\bnext\b(?!\s+to\b)|\bbefore\b|\bafter\b|\bonce\b|\bwhen\b|"
    r"\bso that\b|\bso\b|\bbut\b|\bplus\b|\balso\b|\bwhile\b|\bas well\b|(?=\bwithout\b)")
_AND_RE = re.compile(r"\band\b")
_WORD_RE = re.compile(r"[a-z0-9]+")
_EVERYTHING_RE = re.compile(
    r"\b(?:everything|all(?: of)?(?: the)? (?:things|items|objects|stuff|dishes)|each thing|"
    r"whatever(?: is)?)\s+(?:that (?:is|are) |that s |which (?:is|are) |lying |sitting |left )?"
    r"(?:on|in|inside|at|from|off)\s+(?:the\s+|a\s+|your\s+)?$")
_PREDICATIVE = frozenset(("is", "are", "be", "stays", "stay", "remains", "remain", "gets", "get",
                          "ends", "end", "up", "becomes", "become", "left", "kept", "was", "been",
                          "nice", "and", "very", "really", "properly", "both", "nicely", "good",
                          "should", "must", "needs", "to", "all", "has", "have", "had", "could",
                          "would", "can", "will", "might", "may"))
#: words between a thing and what is said of it: "the mug could end up clean"
_PREDICATIVE_CHAIN = frozenset(("is", "are", "be", "been", "could", "would", "can", "will", "should",
                                "must", "end", "ends", "ended", "up", "get", "gets", "got", "stay",
                                "stays", "remain", "remains", "left", "kept", "has", "have", "all",
                                "both", "nice", "nicely", "properly", "really", "very", "to"))
_DETERMINERS = frozenset(("the", "a", "an", "some", "your", "my", "our", "both", "that", "this",
                          "its", "nice", "fresh", "freshly", "properly", "very", "really", "nicely",
                          "freshly", "spotless"))
_SUBJECTS = frozenset(("somebody", "someone", "nobody", "everyone", "everybody", "the", "it",
                       "there", "we", "i", "you", "they", "he", "she", "this", "that", "my", "our",
                       "your", "their", "his", "her", "its", "a", "an", "kitchen"))
_KEEP_WORDS = frozenset(("leave", "keep", "make", "ensure", "have", "want", "should", "must",
                         "need", "needs", "sit", "rest", "stay", "stays", "remain", "remains"))


@dataclass
class _Thing:
    """A thing a clause acts on: its kind, name, properties asked of it, where it must go."""

    kind: str
    name: str
    start: int
    props: list[tuple[str, bool]] = field(default_factory=list)  # (property, negated)
    loc: str | None = None
    loc_negated: bool = False


@dataclass
class _Clause:
    text: str
    verbs: list[str] = field(default_factory=list)
    verb_words: list[str] = field(default_factory=list)
    negated: bool = False
    things: list[_Thing] = field(default_factory=list)
    locs: list[tuple[int, str, str]] = field(default_factory=list)  # (start, kind, name)
    out_of: list[str] = field(default_factory=list)  # receptacles after "out of"
    src: list[str] = field(default_factory=list)  # things after from / off ("a slice off the loaf")
    destinations: set[int] = field(default_factory=set)  # locs after into / onto / to
    along: list[str] = field(default_factory=list)  # objects after "along with", "as well as"
    unknown_places: list[str] = field(default_factory=list)  # "in the toaster"
    starts_unknown: bool = False  # "teach the apple ...": a verb this grounder does not know
    particles: set[str] = field(default_factory=set)
    bare_props: list[tuple[str, bool]] = field(default_factory=list)  # adjectives about no thing
    unknown: list[str] = field(default_factory=list)
    quantified: str | None = None
    keeps: bool = False
    sentence_start: bool = False

    @property
    def has_content(self) -> bool:
        return bool(self.verbs or self.things or self.locs or self.quantified or self.bare_props)


def tidy_phrases(text: str) -> tuple[str, list[str], bool]:
    """The text with its tidying phrases cut out, the literals they ask for, and whether one of
    them was said with an exception ("every other door")."""
    literals: list[str] = []
    exception = False
    cut = [False] * len(text)
    for pat, lits in _TIDY_PATTERNS:
        found = list(pat.finditer(text))
        if not found:
            continue
        kept = []
        for m in found:
            if _NOT_ASKED_RE.search(text[max(0, m.start() - 40):m.start()]) or re.match(
                    r"\s*(?:needs|is needed|is necessary)", text[m.end():]):
                for i in range(m.start(), m.end()):
                    cut[i] = True  # said, but not asked for
                continue
            kept.append(m)
            before = text[max(0, m.start() - 60):m.start()]
            if _EXCEPTION_RE.search(text[m.start():m.end() + 30]) or re.search(
                    r"\b(?:apart from|except(?: for)?|other than|besides)\b", before):
                exception = True
            for i in range(m.start(), m.end()):
                cut[i] = True
        if not kept:
            continue
        literals.extend(lits)
    # "everything off: tap, microwave, both rings": the list after a tidying phrase names what
    # it already asked for
    for colon in re.finditer(r"[:,]", text):
        k = colon.start() - 1
        while k >= 0 and text[k] == " ":
            k -= 1
        if k < 0 or not cut[k]:
            continue
        end = _SENTENCE_RE.search(text, colon.end())
        end = end.start() if end else len(text)
        listed = text[colon.end():end]
        if colon.group(0) == "," and re.search(r"\b(?:off|on|closed|shut|open)\b", listed):
            continue  # "doors shut, tap and microwave off": a request of its own
        if _only_switches_and_doors(listed):
            for i in range(colon.start(), end):
                cut[i] = True
    # every pattern reads the whole text ("nothing open or on" is doors and switches), then
    # what they read is cut out
    out, i = [], 0
    while i < len(text):
        if cut[i]:
            out.append(" , ")
            while i < len(text) and cut[i]:
                i += 1
        else:
            out.append(text[i])
            i += 1
    return "".join(out), list(dict.fromkeys(literals)), exception


_LIST_WORDS = frozenset(("the", "and", "both", "off", "too", "also", "all", "closed", "shut", "doors",
                         "door", "drawer", "drawers", "of", "it", "including", "even"))


def _only_switches_and_doors(piece: str) -> bool:
    """A list naming appliances and doors only ("tap, microwave, both rings")."""
    ms = mentions(piece)
    if not ms or any(m.kind not in ("appliance", "group", "receptacle", "burner", "door") or (
            m.kind == "receptacle" and m.name not in _OPENABLE_NAMES
            and receptacle_spec(m.name).appliance is None) for m in ms):
        return False
    rest = piece
    for m in sorted(ms, key=lambda m: -m.start):
        rest = rest[:m.start] + " " + rest[m.end:]
    return all(w in _LIST_WORDS for w in _WORD_RE.findall(rest))


def split_clauses(text: str) -> list[tuple[str, bool]]:
    """(clause, starts a sentence) pieces of a normalised text (see the module docstring)."""
    return [(c, first) for c, first, _colon, _sub, _q in _split(text)]


#: words that open a clause of time or condition: its negation is its own ("don't close the
#: fridge once the cup is in it" asks the cup in)
_SUBORDINATORS = frozenset(("once", "when", "while", "before", "after", "so that"))


def _split(text: str) -> list[tuple[str, bool, bool, bool, bool]]:
    """(clause, starts a sentence, ends at a colon, opened by "once", "when", ..., in a question)
    pieces."""
    out = []
    ends = [m.group(0) for m in _SENTENCE_RE.finditer(text)]
    for n_sentence, sentence in enumerate(_SENTENCE_RE.split(text)):
        question = n_sentence < len(ends) and ends[n_sentence] == "?"
        first = True
        pos = 0
        cuts = [(m.start(), m.end(), m.group(0)) for m in _PIECE_RE.finditer(sentence)]
        cuts.append((len(sentence), len(sentence), ""))
        opened_by = ""
        for a, b, word in cuts:
            piece = sentence[pos:a].strip()
            pos = b
            if not piece:
                opened_by = word or opened_by
                continue
            parts = _split_and(piece)
            for k, part in enumerate(parts):
                out.append((part, first, word == ":" and k == len(parts) - 1,
                            opened_by in _SUBORDINATORS, question))
                first = False
            opened_by = word
    return out


def _split_and(piece: str) -> list[str]:
    """Split at an "and" that does not join two things."""
    ms = mentions(piece)
    starts = {m.start for m in ms}
    parts, last = [], 0
    for a in _AND_RE.finditer(piece):
        rest = piece[a.end():]
        lead = len(rest) - len(rest.lstrip())
        pos = a.end() + lead
        words = _WORD_RE.finditer(piece, pos)
        joined = False
        prev_word = _WORD_RE.findall(piece[:a.start()])[-1:]
        next_word = _WORD_RE.findall(rest)[:1]
        if prev_word and next_word and prev_word[0] in ADJECTIVES and next_word[0] in ADJECTIVES \
                and verb_kind(next_word[0]) is None:
            continue  # "hot and cold": two adjectives of one thing
        for w in words:
            if w.start() in starts:
                m = next(x for x in ms if x.start == w.start())
                # "... and bin the loaf": a receptacle used as a verb starts a clause
                follower = _WORD_RE.findall(piece[m.end:])[:1]
                joined = not (m.kind == "receptacle" and piece[m.start:m.end] in (
                    "bin", "trash", "microwave") and follower and (
                    follower[0] in _DETERMINERS or follower[0] in ("what", "it", "them")))
                # "the apple in the fridge and the mug washed": a thing already placed before
                # the "and" closes its clause; what follows is a clause of its own
                before = [x for x in ms if last <= x.start < a.start()]
                if joined and m.kind == "object" and before and before[-1].kind == "receptacle" \
                        and any(x.kind == "object" for x in before) and _role(
                            piece, before[-1], False) == "loc":
                    joined = False
                break
            if w.group(0) in ADJECTIVES and verb_kind(w.group(0)) is not None and w.start() == pos:
                follower = _WORD_RE.findall(piece[w.end():])[:1]
                if follower and (follower[0] in _DETERMINERS or follower[0] in ("it", "them")):
                    break  # "chill the cup and warm the mug": a second verb
            if w.group(0) in _DETERMINERS or w.group(0) in ADJECTIVES:
                continue
            break
        if not joined:
            parts.append(piece[last:a.start()].strip())
            last = a.end()
    parts.append(piece[last:].strip())
    return [p for p in parts if p]


def _words_before(text: str, pos: int, n: int = 4) -> list[str]:
    return _WORD_RE.findall(text[:pos])[-n:]


def _role(text: str, m: Mention, switching: bool) -> str:
    """``loc``, ``src``, ``out_of`` or ``theme`` from the words before the mention ("turn on the
    microwave": with a switching verb, on and off are particles, not places)."""
    before = " ".join(_words_before(text, m.start, 5))
    for _ in range(3):
        before = re.sub(r"\b(the|a|an|some|your|my|our|that|this|its|same|very)\s*$", "", before).strip()
    if switching and re.search(r"\b(on|off)$", before):
        return "theme"
    if re.search(r"\b(out of|outside|away from|outside of)$", before):
        return "out_of"
    for p in sorted(SOURCE, key=len, reverse=True):
        if before.endswith(" " + p) or before == p:
            return "src"
    for p in sorted(LOCATIVE, key=len, reverse=True):
        if before.endswith(" " + p) or before == p:
            return "loc"
    if re.search(r"\b(next to|beside|near|by)$", before):
        return "beside"
    return "theme"


def parse_clause(text: str) -> _Clause:
    c = _Clause(text)
    ms = mentions(text)
    spans = [(m.start, m.end) for m in ms]
    starts = {m.start for m in ms}

    def in_mention(pos: int) -> bool:
        return any(s <= pos < e for s, e in spans)

    adjective_at: dict[int, str] = {}
    neg_at: list[int] = []
    words = list(_WORD_RE.finditer(text))
    for i, w in enumerate(words):
        if in_mention(w.start()):
            continue
        word = w.group(0)
        if word in NEGATIONS:
            c.negated = True
            neg_at.append(w.start())
            continue
        nxt = next((x for x in words[i + 1:] if not in_mention(x.start()) or x.start() in starts),
                   None)
        next_is_thing = nxt is not None and nxt.start() in starts
        thing_follows = False  # a thing after nothing but determiners: "on the table"
        for x in words[i + 1:]:
            if x.start() in starts:
                thing_follows = True
                break
            if x.group(0) not in _DETERMINERS:
                break
        if word in ("on", "off") and thing_follows and not re.search(
                r"\b(turn|switch|flip|shut|put)\w*\s+(on|off)\b", text):
            continue  # a preposition ("on the table"), not a switch's particle
        # "clean the mug", "you've cut a slice": a verb before a determiner or a pronoun; "a clean
        # mug", "clean knife on the table": an adjective right before its noun
        follower = next((x.group(0) for x in words[i + 1:]), "")
        back = i - 1
        while back >= 0 and words[back].group(0) in _PREDICATIVE_CHAIN and not in_mention(
                words[back].start()):
            back -= 1
        things_before = [m for m in ms if m.kind in ("object", "pronoun") and m.end <= w.start()]
        coordinated = len(things_before) >= 2 and re.fullmatch(
            r"\s*(?:,|and|,\s*and)\s+(?:the |a |an |both )?", text[things_before[-2].end:things_before[-1].start])
        if word in ADJECTIVES and back >= 0 and in_mention(words[back].start()) and any(
                m.end == words[back].end() and m.kind in ("object", "pronoun") for m in ms) and \
                follower not in _DETERMINERS and follower not in ("it", "them", "one") and \
                not coordinated:
            continue  # "the bowl clean in the cupboard": said of the thing before (read there)
        as_verb = verb_kind(word) is not None and (
            follower in _DETERMINERS or follower in ("it", "them", "up", "off", "out", "one")
            or follower == "")
        if word in ADJECTIVES and not as_verb and (next_is_thing or verb_kind(word) is None):
            adjective_at[w.start()] = ADJECTIVES[word]
            continue
        kind = verb_kind(word)
        if kind is not None:
            if kind == "heat" and word == "microwave":
                continue
            c.verbs.append(kind)
            c.verb_words.append(stem(word))
            continue
        if word in _PARTICLES:
            c.particles.add(word)
            continue
        if word in STOPWORDS or word.isdigit() or word in ("of", "de", "with", "wants", "goes",
                                                           "ends", "ended", "including"):
            continue
        c.unknown.append(word)
    c.keeps = (bool(set(c.verb_words) & _KEEP_WORDS) or "running" in c.particles
               or " with " in f" {text} " or bool(re.search(r"\b(stays?|remains?|left)\b", text)))
    if c.verb_words == ["open"] and ms and ms[0].kind == "receptacle" and re.search(
            rf"^(?:the )?{re.escape(text[ms[0].start:ms[0].end])}(?: door)? (?:is |left |still )?open\b", text):
        c.keeps = True  # "fridge open" said as it should end, a note's or a spec's end state
    # "in the toaster": a place this kitchen does not have
    for w in words:
        if in_mention(w.start()) or w.group(0) not in ("in", "into", "inside", "onto", "on"):
            continue
        for x in words[words.index(w) + 1:]:
            if x.start() in starts:
                break
            if x.group(0) in _DETERMINERS:
                continue
            if x.group(0) in c.unknown and x.group(0) not in _NOT_PLACES:
                c.unknown_places.append(x.group(0))
            break
    c.starts_unknown = bool(words) and words[0].group(0) in c.unknown

    # "turn on the microwave": on and off are the switch's particles, not places
    switching = bool(re.search(r"\b(turn|switch|flip|flick)\w*\b", text))
    # a receptacle used as a verb: "microwave the apple", "bin the loaf"
    after_first = _WORD_RE.findall(text[ms[0].end:])[:1] if ms else []
    polite = ms and all(w in ("could", "you", "please", "would", "can", "kindly", "just", "go",
                              "and", "now")
                        for w in _WORD_RE.findall(text[:ms[0].start]))
    if ms and ms[0].kind == "receptacle" and polite and any(
            m.kind in ("object", "pronoun") for m in ms[1:]) and after_first and (
            after_first[0] in _DETERMINERS or after_first[0] in ("what", "it", "them")
            or any(m.start == ms[0].end + 1 for m in ms[1:])):
        first = text[ms[0].start:ms[0].end]
        if ms[0].name == "microwave":
            c.verbs.insert(0, "heat")
            c.verb_words.insert(0, "microwave")
            c.starts_unknown = False
            ms = ms[1:]
        elif ms[0].name == "trash_can" and first in ("bin", "trash"):
            c.verbs.insert(0, "discard")
            c.verb_words.insert(0, first)
            c.starts_unknown = False
            ms = ms[1:]
    for m in ms:
        role = _role(text, m, switching)
        if m.kind in ("receptacle", "object") and role == "loc":
            q = _EVERYTHING_RE.search(text[: m.start])
            if q is not None and m.kind == "receptacle":
                c.quantified = m.name
                continue
            c.locs.append((m.start, m.kind, m.name))
            if re.search(r"\b(into|onto|to|in to|on to)\s+(?:the |a |your )?$", text[:m.start]):
                c.destinations.add(m.start)
            continue
        if m.kind == "pronoun" and re.search(r"\b(?:with|beside|next to|by|near)\s+$", text[:m.start]):
            continue  # "the cup on the table with it": a neighbour, not a request
        if m.kind == "pronoun" and m.name in ("in there", "into it", "inside it", "in it", "on it",
                                              "on there", "onto it", "there"):
            if m.name != "there" or {"place", "discard"} & set(c.verbs):
                c.locs.append((m.start, "pronoun", m.name))
            continue
        if role == "out_of" and m.kind == "receptacle":
            c.out_of.append(m.name)
            continue
        if role == "src":
            q = _EVERYTHING_RE.search(text[: m.start])
            if q is not None and m.kind == "receptacle":
                c.quantified = m.name
            c.src.append(m.name)
            continue
        if m.kind == "object" and object_spec(m.name).is_knife and re.search(
                r"\bwith\s+(?:the |a |your )?$", text[:m.start]) and (
                "slice" in [verb_kind(w) for w in _WORD_RE.findall(text)]
                or (len(ms) == 1 and re.match(r"\s*with\b", text))):
            continue  # "cut a slice with the knife": the tool, not a thing to move
        if m.kind == "object" and re.search(r"\b(along with|together with|as well as|with the rest "
                                            r"of)\s+(?:the |a )?$", text[:m.start]):
            c.along.append(m.name)  # "the knife ... along with the sponge": the same request
            continue
        if m.kind == "object" and c.locs and re.search(r"\bwith\s+(?:the |a )?$", text[:m.start]) \
                and not re.match(r"\s*(?:inside|in it|in there)\b", text[m.end:]):
            c.along.append(m.name)  # "in the drawer with the sponge": there too
            continue
        if role == "beside":
            continue  # "next to a clean mug": a neighbour, not a request
        thing = _Thing(m.kind, m.name, m.start)
        for pos, p in adjective_at.items():
            if pos < m.start and _only_determiners_between(text, pos, m.start):
                thing.props.append((p, any(n < pos for n in neg_at)))
        after_m = list(_WORD_RE.finditer(text, m.end))
        prenominal = {pos for pos in adjective_at if any(
            t > pos and _only_determiners_between(text, pos, t) for t in starts)}
        after = [x.group(0) for x in after_m]
        j = 0
        neg = False
        while j < len(after) and (after[j] in _PREDICATIVE or after[j] in NEGATIONS or (
                j == 0 and after[j] in ("that", "which"))):
            neg = neg or after[j] in NEGATIONS
            j += 1
        # "cold cup and hot mug": an adjective right before the next thing is that thing's
        if j < len(after) and after[j] in ADJECTIVES and verb_kind(after[j]) != "slice" and \
                after_m[j].start() not in prenominal:
            thing.props.append((ADJECTIVES[after[j]], neg))
            # "hot and cold", "clean, cold": adjectives said together ask for each
            k = j + 1
            while k + 1 < len(after) and after[k] in ("and", "or") and after[k + 1] in ADJECTIVES \
                    and after_m[k + 1].start() not in prenominal:
                thing.props.append((ADJECTIVES[after[k + 1]], neg))
                k += 2
        if j < len(after) and after[j] == "inside" and m.kind == "object" and not (
                j + 1 < len(after) and (after[j + 1] in _DETERMINERS or after[j + 1] == "of")):
            thing.loc = "inside:"  # "with the mug inside": in the clause's receptacle
        c.things.append(thing)
    # adjectives that qualify nothing named here ("washed", "heated up")
    used = {p for t in c.things for p, _ in t.props}
    for pos, p in adjective_at.items():
        if not any(pos < t.start for t in c.things) and p not in used:
            c.bare_props.append((p, any(n < pos for n in neg_at)))
    # each thing goes to the first place named after it, else the last one before it
    for t in c.things:
        if t.loc == "inside:":
            recs = [x.name for x in c.things if x.kind == "receptacle"]
            t.loc = f"receptacle:{recs[0]}" if recs else "pronoun:in it"
            continue
        after = [loc for loc in c.locs if loc[0] > t.start]
        before = [loc for loc in c.locs if loc[0] < t.start]
        pick = after[0] if after else (before[-1] if before else None)
        if pick is not None:
            t.loc = f"{pick[1]}:{pick[2]}"
    return c


#: words after "in" or "on" that are times and manners, not places this kitchen lacks
_NOT_PLACES = frozenset(("morning", "evening", "afternoon", "night", "lunch", "dinner", "breakfast",
                         "tonight", "tomorrow", "minute", "moment", "while", "hour", "week", "day",
                         "time", "future", "meantime", "case", "general", "particular", "fact",
                         "since", "order", "advance", "place", "total", "turn", "turns", "there",
                         "between", "person", "hurry", "bit", "second", "sec", "half", "way"))

_PAST = frozenset(("left", "was", "were", "been", "had", "gone", "forgot", "forgotten", "about"))


#: "the loaf is still in the fridge", "the mug has been sitting dirty", "the pan got shoved in":
#: how things are now, said without asking for anything
_STATE_TOLD = re.compile(r"\b(?:is|are|was|were) (?:still|again|already|currently|now|just|all still|"
                         r"sitting|lying|left|standing|hanging|been)\b|\b(?:has|have|had) (?:been|gone|"
                         r"ended up|got|gotten)\b|\bgot (?:shoved|left|put|stuck|dumped|thrown)\b|"
                         r"\b(?:whoever|somebody|someone|the kids|they) (?:\w+ ){0,3}?(?:put|left|made|used|"
                         r"shoved)\b")
#: "the microwave is open and the tap is running": a state, told
_STATE_IS = re.compile(r"\b(?:is|are) (?:all |both )?(?:open|opened|on|running|dirty|going|dripping|humming|"
                       r"burning|empty|full|stale|mushy|grubby|greasy|filthy|out)\b")
_ASKS = re.compile(r"\b(?:should|must|needs?|has to|have to|wants?|belongs?|can go|goes|go|ought|"
                   r"please|would like|want|like it|could you|can you|so|make sure|ensure|see that|i like|"
                   r"i need|let)\b")


def _told_by_someone(c: _Clause) -> bool:
    words = _WORD_RE.findall(c.text)
    return bool(words) and words[0] in _SUBJECTS and words[0] not in ("the", "a", "an", "it",
                                                                      "this", "that")


def _describes(c: _Clause, question: bool = False) -> bool:
    """A clause that tells how things are ("somebody left the drawer open", "I'm about to load
    the fridge", "the loaf is still in the fridge"): it starts with someone and speaks in the past
    or of what is coming, or says how a thing is now and asks nothing. In a question ("could the
    fridge be shut and the tap off?") a state is what is asked for."""
    if _told_by_someone(c) and bool(_PAST & set(_WORD_RE.findall(c.text)[1:4])):
        return True
    if question or _ASKS.search(c.text) or set(c.verbs) - {"place", "goto", "close", "open",
                                                            "switch"}:
        return False
    return bool(_STATE_TOLD.search(c.text) or _STATE_IS.search(c.text))


def _only_determiners_between(text: str, a: int, b: int) -> bool:
    between = _WORD_RE.findall(text[a:b])[1:]
    return all(w in _DETERMINERS or w in ADJECTIVES for w in between)


@dataclass
class _Reading:
    """What the clauses asked for so far."""

    true: list[str] = field(default_factory=list)
    false: list[str] = field(default_factory=list)
    means_true: list[str] = field(default_factory=list)  # steps that are no end condition
    switched_on: list[tuple[str, bool]] = field(default_factory=list)  # (appliance, said to stay)
    opened_as_step: list[str] = field(default_factory=list)
    kept_closed: list[str] = field(default_factory=list)
    impossible: list[str] = field(default_factory=list)
    ambiguous: list[tuple[str, tuple[str, ...]]] = field(default_factory=list)
    placed: set[str] = field(default_factory=set)
    receptacles_named: list[str] = field(default_factory=list)  # every one, in order


class RulesGrounder(GoalGrounder):
    """Keyword and grammar rules over the kitchen's words (see the module docstring)."""

    name = "rules"

    def _ground(self, instruction: str, facts: np.ndarray | None) -> Grounding:
        text = normalise(instruction).replace("(", " , ").replace(")", " , ")
        text, typos = correct_typos(plain_request(text))
        text, tidy_false, exception = tidy_phrases(text)
        r = _Reading()
        confidence = 0.7 ** typos  # a corrected word is a guess: two in one text are refused
        history: list[list[str]] = []  # the objects of each clause that named some
        last_slice: str | None = None
        last_receptacles: list[str] = []
        last_burner: str | None = None
        last_appliance: str | None = None
        prev: _Clause | None = None
        topic: str | None = None
        describing = False
        pending: list[_Thing] = []  # "the tap, the burners and the microwave off": a list first
        pending_objects: list[str] = []  # "cup, bowl -> cabinet"
        pieces = _split(text)
        for index, (text_c, sentence_start, colon, subordinate, question) in enumerate(pieces):
            c = parse_clause(text_c)
            _same_place(c, r)
            following = ""  # the rest of the sentence
            for nxt in pieces[index + 1:]:
                if nxt[1]:
                    break
                following += " " + nxt[0]
            if c.unknown_places and not c.locs:
                r.impossible.append(f"there is no {c.unknown_places[0]} in this kitchen")
            edge = index == 0 or index == len(pieces) - 1
            if edge and not c.has_content and not c.particles and len(c.unknown) <= 2 and \
                    len(_WORD_RE.findall(c.text)) <= 3:
                # "Righto", "grand", "Regards, Facilities": a greeting, a sign-off or a name at
                # either end of the text, naming nothing in the kitchen and asking nothing
                confidence *= 0.9 ** len(c.unknown)
                prev = c
                continue
            if c.starts_unknown:
                # an imperative this grounder does not know ("teach the apple to swim"): it asks
                # for something, but not anything read here
                confidence *= 0.35 ** len(c.unknown)
                c.unknown = []
                prev = c
                continue
            if sentence_start:
                pending = []
            if sentence_start:
                topic = None
                describing = False
            if not c.has_content:
                if c.unknown:
                    first = _WORD_RE.findall(c.text)[:1]
                    describes = bool(first) and first[0] in _SUBJECTS
                    # a clause naming nothing in the kitchen and asking nothing: talk around the
                    # request ("following up on this morning", "as agreed")
                    names = bool(mentions(c.text))
                    confidence *= (0.8 if describes or not names else 0.35) ** len(c.unknown)
                continue
            # a place alone before a colon: the topic of the sentence's verbless clauses
            receptacle_only = (not c.verbs and not c.bare_props and not c.locs and c.things
                               and all(t.kind == "receptacle" for t in c.things)
                               and not c.particles & {"open", "closed", "shut", "on", "off",
                                                      "running"})
            if receptacle_only and len(c.things) == 1 and colon:
                topic = c.things[0].name
                last_receptacles = [topic]
                continue
            switchable_only = (not c.verbs and not c.bare_props and not c.locs and c.things
                               and all(t.kind in ("receptacle", "appliance", "group", "burner")
                                       for t in c.things) and not c.particles)
            # "kill the tap, the microwave and both burners": the list goes on with the verb
            continues_switch = prev is not None and not sentence_start and bool(
                set(prev.verbs) & {"switch", "open", "close"})
            if switchable_only and continues_switch:
                pass
            elif switchable_only and history and len(c.things) == 1 and c.things[0].kind == \
                    "receptacle" and not re.search(r"\b(on|off|open|closed?|shut|running)\b",
                                                   following):
                # "knife: wash it, then dining table": where the things named last go
                c.locs = [(c.things[0].start, "receptacle", c.things[0].name)]
                c.things = []
            elif switchable_only:
                pending.extend(c.things)
                continue
            objects_only = (not c.verbs and not c.bare_props and not c.locs and c.things and not colon
                            and all(t.kind == "object" and not t.props for t in c.things)
                            and not c.particles and not sentence_start is None)
            if objects_only and index + 1 < len(pieces) and not pieces[index + 1][1]:
                slices = [t.name for t in c.things if t.name in _LOAF_OF]
                if slices:
                    last_slice = slices[-1]  # "one slice off the loaf, the slice in the fridge"
                pending_objects.extend(t.name for t in c.things)
                history.append([t.name for t in c.things])
                if sentence_start:
                    prev = c  # "Knife and sponge, both in the drawer.": no verb from before
                continue
            if pending and (c.particles & {"on", "off", "running", "open", "closed", "shut"}
                            or set(c.verbs) & {"switch", "open", "close"}):
                c.things = pending + c.things
                pending = []
            things_kinds = {t.kind for t in c.things}
            if _run_together(c.text) >= 2:
                confidence *= 0.2  # "fridge mug the open drawer burner apple": nouns run together
            if not c.verbs and not c.locs and len(c.things) >= 3 and len(things_kinds) >= 2 and \
                    not (things_kinds <= {"appliance", "receptacle", "group", "burner", "door"}
                         and c.particles & {"on", "off", "running", "open", "closed", "shut"}):
                confidence *= 0.2  # "fridge mug the open drawer burner apple": no request shape
            recs_here = [t.name for t in c.things if t.kind == "receptacle"] + \
                [n for _, k, n in c.locs if k == "receptacle"]
            if (_describes(c, question) and not (subordinate and not _told_by_someone(c))) or (
                    describing and not c.verbs):
                describing = True
                # "somebody left the drawer open": how things are, not what to do; it still
                # names what later pronouns refer to ("... so don't close it")
                if recs_here:
                    last_receptacles = recs_here
                named = [t.name for t in c.things if t.kind == "object"]
                if named:
                    history.append(named)
                continue
            describing = False
            continued = not c.verbs and prev is not None and not sentence_start
            if not c.verbs and prev is not None and prev.verbs and (c.things or c.locs) and \
                    not sentence_start:
                # the verb carries over, except one that changes an object: "wash it, then onto
                # the burner" puts it on the burner
                objects_here = any(t.kind in ("object", "pronoun") for t in c.things)
                own_place = c.locs and any(t.kind in ("object", "pronoun") for t in c.things)
                carried = [(v, w) for v, w in zip(prev.verbs, prev.verb_words)
                           if not (v in ("clean", "heat", "cool", "slice") and (
                               not c.things or own_place))
                           and (objects_here or c.locs or v in ("switch", "open", "close"))]
                if c.particles & {"on", "off", "running", "going"}:
                    carried = [(v, w) for v, w in carried if v not in ("open", "close")]
                if c.particles & {"open", "closed", "shut"}:
                    carried = [(v, w) for v, w in carried if v != "switch"]
                c.verbs = [v for v, _ in carried]
                c.verb_words = [w for _, w in carried]
                c.negated = c.negated or (prev.negated and not subordinate)
                c.keeps = c.keeps or prev.keeps
                if "switch" in c.verbs:
                    c.particles |= prev.particles & {"on", "off"}
                # "put the cup in the fridge, then the apple": the place carries over too
                placed_things = [t for t in c.things if t.kind == "object"]
                if {"place", "discard"} & set(c.verbs) and not c.locs and prev.locs and \
                        placed_things and all(t.loc is None for t in placed_things) and \
                        len(placed_things) == len(c.things):
                    start, kind, name = prev.locs[-1]
                    for t in placed_things:
                        t.loc = f"{kind}:{name}"
            if "slice" in c.verbs:
                cut = [o for o in [t.name for t in c.things if t.kind == "object"] + c.out_of
                       + c.src if o in _SLICE_OF or o in _LOAF_OF]
                if cut:
                    last_slice = _SLICE_OF.get(cut[0], cut[0])
            named_slices = [t.name for t in c.things if t.kind == "object" and t.name in _LOAF_OF]
            if named_slices and "slice" not in c.verbs:
                last_slice = named_slices[-1]  # "one slice off the bread. that slice ..."
            objects = self._objects(c, history, last_slice)
            if c.along and history:
                objects = [(o, _Thing("object", o, -1)) for o in history[-1]] + objects
            # "put it in the drawer along with the sponge": the sponge goes there too
            along_loc = f"{c.locs[-1][1]}:{c.locs[-1][2]}" if c.locs else None
            objects += [(o, _Thing("object", o, -1, [], along_loc)) for o in c.along]
            if pending_objects and objects and (c.locs or c.verbs):
                # "cup, bowl -> cabinet": the list before shares the request
                first = objects[0][1]
                for o in pending_objects:
                    t = _Thing("object", o, first.start, list(first.props), first.loc)
                    objects.insert(0, (o, t))
            pending_objects = []
            if c.quantified is not None:
                if facts is None:
                    r.ambiguous.append((f"'everything' {receptacle_spec(c.quantified).text}: no "
                                        "observation says what is there", ("*",)))
                else:
                    objects += [(o, _Thing("object", o, -1)) for o in _objects_at(facts, c.quantified)]
            if "slice" in c.verbs and last_slice is None:
                cut = [o for o, _ in objects if o in _SLICE_OF or o in _LOAF_OF]
                if cut:
                    last_slice = _SLICE_OF.get(cut[0], cut[0])
            # a clause with only a place, or only a property, completes the last things named
            if not objects and not c.things and history and (
                    c.locs or c.bare_props or set(c.verbs) & {"discard", "place", "clean", "heat",
                                                               "cool"}):
                objects = [(o, _Thing("object", o, -1)) for o in history[-1]]
            before = len(r.true) + len(r.false) + len(r.means_true) + len(r.switched_on)
            # a place pronoun ("on it", "in there") refers first to a place named in the clause
            places_here = recs_here or last_receptacles
            self._clause(r, c, objects, topic, places_here, last_burner, last_appliance,
                         last_slice)
            produced = len(r.true) + len(r.false) + len(r.means_true) + len(r.switched_on) > before
            if c.unknown:
                first = _WORD_RE.findall(c.text)[:1]
                describes = bool(first) and first[0] in _SUBJECTS
                confidence *= (0.8 if produced or describes else 0.35) ** len(c.unknown)
            named = [o for o, _ in objects]
            if named:
                if "slice" in c.verbs and last_slice:
                    named = [last_slice if (o in _SLICE_OF or o == last_slice) else o
                             for o in named if o != "knife"] or named
                history.append(list(dict.fromkeys(named)))
            recs = [t.name for t in c.things if t.kind == "receptacle"] + \
                   [n for _, k, n in c.locs if k == "receptacle"]
            r.receptacles_named.extend(recs)
            if recs:
                # "the apple in the fridge and the loaf in the cabinet, and shut both": a clause
                # that continues the one before adds its places to those it named
                last_receptacles = list(dict.fromkeys(last_receptacles + recs)) if continued \
                    else recs
            for t in c.things:
                if t.kind == "receptacle" and t.name in _BURNERS:
                    last_burner = t.name
                if t.kind in ("receptacle", "appliance"):
                    n = t.name if t.name in _APPLIANCE_NAMES else receptacle_spec(t.name).appliance \
                        if t.kind == "receptacle" else t.name
                    if n:
                        last_appliance = n
            for _, k, n in c.locs:
                if k == "receptacle" and n in _BURNERS:
                    last_burner = n
                if k == "receptacle" and receptacle_spec(n).appliance:
                    last_appliance = receptacle_spec(n).appliance  # "pan on the ring and light it"
            prev = c
        return self._conclude(r, tidy_false, exception, confidence)

    # -- one clause ---------------------------------------------------------------------------
    @staticmethod
    def _objects(c: _Clause, history: list[list[str]], last_slice: str | None):
        """(object, thing) pairs the clause acts on, pronouns resolved."""
        out = []
        explicit = sum(1 for t in c.things if t.kind == "object")
        for t in c.things:
            if t.kind == "object":
                out.append((t.name, t))
            elif t.kind == "pronoun" and t.name == "it" and any(
                    x.kind == "object" and x.start < t.start for x in c.things):
                # "nuke the mug till it is hot": the mug
                thing = [x for x in c.things if x.kind == "object" and x.start < t.start][-1]
                thing.props.extend(t.props)
                if thing.loc is None:
                    thing.loc = t.loc
                out = [(n, th) for n, th in out if n != thing.name] + [(thing.name, thing)]
            elif t.kind == "pronoun":
                if explicit >= 2 and t.name in ("both", "them both", "both of them"):
                    continue  # "the tomato and the bread both go ...": a quantifier, no pronoun
                if t.name == "each":
                    continue  # "closing each": the doors, resolved there
                for o in RulesGrounder._resolve(t.name, history, last_slice, c):
                    out.append((o, t))
        return out

    @staticmethod
    def _resolve(pronoun: str, history: list[list[str]], last_slice: str | None,
                 c: _Clause) -> list[str]:
        last = history[-1] if history else []
        if pronoun == "it" and last_slice and re.search(r"\b(?:rest|remainder|what is left) of\s+$",
                                                        c.text[:_pronoun_start(c, pronoun)]):
            return [_LOAF_OF[last_slice]]  # "the slice in the fridge, the rest of it in the bin"
        if pronoun in _REST:
            return [_LOAF_OF[last_slice]] if last_slice else list(last[-1:])
        if "cut" in pronoun or "slice" in pronoun or "piece" in pronoun:
            if last_slice:
                return [last_slice]
            for o in reversed(last):
                if o in _SLICE_OF:
                    return [_SLICE_OF[o]]
            return []
        if pronoun in ("them", "both", "both of them", "them both", "those", "both of those",
                       "all of them"):
            if len(last) >= 2 or len(history) < 2:
                return list(last)
            return list(dict.fromkeys(history[-2] + last))
        if pronoun == "it" and ({"open", "close", "switch"} & set(c.verbs)
                                or c.particles & {"open", "closed", "shut", "running", "on", "off"}) \
                and not c.locs:
            return []  # "close it", "leave it running": a door or a switch, resolved there
        return list(last[-1:])

    def _clause(self, r: _Reading, c: _Clause, objects, topic, last_receptacles, last_burner,
                last_appliance, last_slice) -> None:
        verbs = set(c.verbs)
        neg = c.negated
        receptacle_themes = [t.name for t in c.things if t.kind == "receptacle"]
        appliance_themes = [t.name for t in c.things if t.kind == "appliance"]
        groups = [t.name for t in c.things if t.kind == "group"]
        here = [n for _, k, n in c.locs if k == "receptacle" and n in _BURNERS] + [
            t.name for t in c.things if t.kind == "receptacle" and t.name in _BURNERS]
        burner = here[-1] if here else last_burner
        burners = [burner for t in c.things if t.kind == "burner" and burner]
        burner_groups = [t for t in c.things if t.kind == "burner" and not burner]
        pronoun_its = [t for t in c.things if t.kind == "pronoun" and t.name == "it"]
        changes = verbs & {"clean", "heat", "cool", "slice"}

        # properties from adjectives and from verbs that change an object
        for o, thing in objects:
            for p, pneg in thing.props:
                self._property(r, o, p, pneg or (neg and not c.bare_props and p not in ()))
            for p, pneg in c.bare_props:
                self._property(r, o, p, pneg)
            if "clean" in verbs:
                self._property(r, o, "clean", neg)
            if "heat" in verbs:
                self._property(r, o, "hot", neg)
            if "cool" in verbs:
                self._property(r, o, "cold", neg)
        if "slice" in verbs:
            # "cut the bread slice" (an existing slice), not "cut a slice of bread" (a new one)
            named_slices = [t.name for t in c.things if t.kind == "object" and t.name in _LOAF_OF
                            and not re.search(r"\b(slice|piece)s? (?:of|off|from|cut from)\b",
                                              c.text[t.start:t.start + 40])
                            and not re.search(r"\b(?:a|an|one|1|me a|me one)\s+$", c.text[:t.start])]
            if named_slices and not [t for t in c.things if t.kind == "object"
                                     and t.name in _SLICE_OF]:
                r.impossible.append(f"{object_spec(named_slices[0]).text} cannot be sliced again")
            sliceable = [o for o, _ in objects if o in _SLICE_OF or o in _LOAF_OF]
            sliceable += [o for o in c.out_of if o in _SLICE_OF]
            if sliceable:
                loaf = _LOAF_OF.get(sliceable[0], sliceable[0])
                self._property(r, loaf, "sliced", neg)
            elif objects:
                for o, _ in objects:
                    if object_spec(o).is_knife:
                        continue
                    r.impossible.append(f"{object_spec(o).text} cannot be sliced")

        # where objects must end
        places = verbs & {"place", "discard"} or (not verbs and objects)
        if "goto" in verbs and objects:
            places = True
        for o, thing in objects:
            where = None
            if thing.loc is not None:
                kind, name = thing.loc.split(":")
                if kind == "object":
                    r.impossible.append(f"{object_spec(name).text} is not a place to put things")
                    continue
                if kind == "pronoun":
                    name = last_receptacles[-1] if last_receptacles else None
                where = name
            elif c.locs and not c.things:
                kind, name = c.locs[-1][1], c.locs[-1][2]
                where = (last_receptacles[-1] if last_receptacles else None) if kind == "pronoun" \
                    else name
            elif topic is not None and not c.verbs:
                where = topic
            elif "discard" in verbs:
                where = "trash_can"
            if where is None:
                if places and "away" in c.particles and "discard" not in verbs:
                    r.ambiguous.append(("'put away' without saying where", (o,)))
                if c.out_of and (verbs & {"place"}) and c.keeps:
                    for rec in c.out_of:
                        r.false.append(location_fact(o, rec))
                continue
            # "wash the mug in the sink": where it is washed, not where it ends; "wash -> cabinet"
            # (into, onto) is where it goes
            static = not any(loc[0] in c.destinations for loc in c.locs)
            if changes and static and c.locs and not (verbs & {"place", "discard"}):
                continue
            r.placed.add(o)
            self._place(r, o, where, neg)
        if places and c.quantified is None and not objects and receptacle_themes and not (
                verbs & {"open", "close", "switch"}) and not c.particles & {"open", "closed",
                                                                          "shut", "on", "off",
                                                                          "running", "going"}:
            for name in receptacle_themes:
                r.impossible.append(f"{receptacle_spec(name).text} is not something the robot can "
                                    "move")

        # "keep holding it": in the hand at the end
        if "pickup" in verbs and c.keeps:
            for o, _ in objects:
                (r.false if neg else r.true).append(f"holding({o})")

        # "go to the sink": where the robot ends
        if "goto" in verbs and not objects and not (verbs & {"open", "close", "switch"}):
            where = c.locs[-1][2] if c.locs and c.locs[-1][1] == "receptacle" else None
            if where is None and groups:
                where = "burner_left"  # the stove's station
            if where is not None:
                station = receptacle_spec(where).station
                (r.false if neg else r.true).append(f"at({station})")

        # doors
        doors = [n for n in receptacle_themes if n in _OPENABLE_NAMES]
        door_words = [t for t in c.things if t.kind == "door"]
        if door_words and not doors:
            # "with the door left open", "both doors closed": the doors of the places named last
            many = any(t.name in ("both doors", "the doors") for t in door_words)
            openable = [n for n in last_receptacles if n in _OPENABLE_NAMES]
            doors = openable[-2:] if many else openable[-1:]
        if not doors and any(t.kind == "pronoun" and t.name in ("each", "each of them")
                             for t in c.things) and ({"close", "open"} & verbs):
            doors = [n for n in last_receptacles if n in _OPENABLE_NAMES][-2:]
        if not doors and not c.things and not c.locs and not objects and c.text.startswith("be ") and (
                {"open", "close"} & verbs or c.particles & {"open", "closed", "shut"}):
            # "the drawer left open and also be closed": the same door
            doors = [n for n in last_receptacles[-1:] if n in _OPENABLE_NAMES]
        if not doors and pronoun_its and ({"open", "close"} & verbs or c.particles & {
                "open", "closed", "shut"}):
            doors = [n for n in last_receptacles[-1:] if n in _OPENABLE_NAMES]
        if not doors and any(t.kind == "pronoun" and t.name in ("them", "both", "them both",
                                                                 "both of those", "those",
                                                                 "both of them")
                             for t in c.things) and ({"close", "open"} & verbs):
            doors = [n for n in last_receptacles if n in _OPENABLE_NAMES][-2:]
            if len(doors) < 2:
                # "3) close both of those": the last two doors named, in earlier lines too
                recent = [n for n in reversed(r.receptacles_named) if n in _OPENABLE_NAMES]
                doors = list(dict.fromkeys(recent))[:2][::-1]
        for name in receptacle_themes:
            if name not in _OPENABLE_NAMES and verbs & {"open", "close"} and not objects and not (
                    c.particles & {"on", "off", "running"} and receptacle_spec(name).appliance):
                r.impossible.append(f"{receptacle_spec(name).text} has no door to open or close")
        closing = "close" in verbs or bool(c.particles & {"closed", "shut"})
        opening = "open" in verbs or "open" in c.particles
        state_of = {}
        if closing and opening:
            # "the fridge open and the drawer shut": each door takes the state word after it
            state_of = _door_states(c, doors)
        for name in doors:
            if name in state_of:
                if state_of[name] is None:
                    r.impossible.append(f"the goal contradicts itself: the {name} both open and "
                                        "closed")
                    continue
                closing, opening = state_of[name] == "closed", state_of[name] == "open"
            lit = f"open({name})"
            if closing and not opening:
                if neg:
                    r.true.append(lit)  # "don't shut the drawer", "without closing it"
                else:
                    r.false.append(lit)
                    if c.keeps:
                        r.kept_closed.append(name)
            elif opening:
                if neg:
                    r.false.append(lit)
                elif c.keeps:
                    r.true.append(lit)
                else:
                    r.means_true.append(lit)
                    r.opened_as_step.append(name)

        # switches
        switched = list(appliance_themes) + burners
        for g in groups:
            switched += APPLIANCE_GROUPS[g]
        for _ in burner_groups:
            switched += list(_BURNERS)
        if verbs & {"switch"} or c.particles & {"on", "off", "running", "going"}:
            for name in receptacle_themes:
                if name in _APPLIANCE_NAMES:
                    switched.append(name)
                elif receptacle_spec(name).appliance is not None:
                    switched.append(receptacle_spec(name).appliance)
            if not switched and pronoun_its and last_appliance:
                switched.append(last_appliance)
        if "switch" in verbs and c.particles & {"on", "off"}:
            for t in c.things:
                if t.kind != "receptacle" or t.name in _APPLIANCE_NAMES or \
                        receptacle_spec(t.name).appliance is not None:
                    continue
                # "switch on the refrigerator", "turn the fridge on": the verb's own object
                if re.search(r"\b(?:switch|turn|flip|flick)\w*\s+(?:on |off )?(?:the |that |this )?$",
                             c.text[:t.start]):
                    r.impossible.append(f"{receptacle_spec(t.name).text} does not switch on or off")
        off = "off" in c.particles or bool({"stop", "kill"} & set(c.verb_words))
        on = ("on" in c.particles or "running" in c.particles or "going" in c.particles
              or {"start", "run", "light", "ignite", "fire"} & set(c.verb_words)) and not off
        for name in dict.fromkeys(switched):
            if name not in _APPLIANCE_NAMES:
                continue
            lit = f"is_on({name})"
            if off:
                (r.true if neg else r.false).append(lit)
            elif on:
                if neg:
                    r.false.append(lit)
                else:
                    r.switched_on.append((name, c.keeps))

    # -- pieces ------------------------------------------------------------------------------
    @staticmethod
    def _place(r: _Reading, obj: str, target: str, negated: bool) -> None:
        if target not in _RECEPTACLE_NAMES:
            # "pop it into the mug": an object named where a place should be
            r.impossible.append(f"{object_spec(target).text} is not a place to put things")
            return
        lit = location_fact(obj, target)
        (r.false if negated else r.true).append(lit)

    @staticmethod
    def _property(r: _Reading, obj: str, prop: str, negated: bool) -> None:
        if prop == "sliced" and obj in _LOAF_OF:
            obj = _LOAF_OF[obj]
        lit = f"{prop}({obj})"
        if lit not in FACT_INDEX:
            word = {"clean": "be cleaned", "hot": "be heated", "cold": "be cooled",
                    "sliced": "be sliced"}[prop]
            r.impossible.append(f"{object_spec(obj).text} cannot {word}")
            return
        (r.false if negated else r.true).append(lit)

    def _conclude(self, r: _Reading, tidy_false: list[str], exception: bool,
                  confidence: float) -> Grounding:
        if r.impossible:
            return Grounding(None, 0.0, self.name,
                             reason="the kitchen cannot do this: " + "; ".join(
                                 dict.fromkeys(r.impossible)))
        true = list(r.true)
        asked = {k.split("(")[0] for k in true}
        for name, stays in r.switched_on:
            # switching on is a step where it serves a change asked for, unless it must stay on
            if stays or _SERVES.get(name) not in asked:
                true.append(f"is_on({name})")
        for name in r.opened_as_step:
            if name in r.kept_closed:
                return Grounding(None, 0.0, self.name,
                                 reason=f"the goal contradicts itself: open the {name} and keep "
                                        "it closed")
        false = list(r.false)
        for lit in tidy_false:
            if lit in true and exception:
                continue  # "every other door closed": not the one asked open
            false.append(lit)
        if not true and not false:
            true = list(r.means_true)  # "open the fridge" alone is its own goal
        if not true and not false:
            return Grounding(None, 0.0, self.name,
                             reason="it names nothing in the kitchen the robot could change")
        try:
            goal = normalise_goal(make_goal(true, false))
        except ConfigError as e:
            return Grounding(None, 0.0, self.name, reason=str(e))
        ambiguous = [why for why, objs in r.ambiguous if not set(objs) <= r.placed]
        if ambiguous:
            confidence *= 0.3 ** len(ambiguous)
        return Grounding(goal, float(confidence), self.name,
                         reason="; ".join(dict.fromkeys(ambiguous)))


_REST = REST_PRONOUNS + ("the rest of it",)


_SAME_PLACE = re.compile(r"\b(?:the )?same (?:place|spot|receptacle|one) as (?:the |a |that )?$")


def _same_place(c: _Clause, r: _Reading) -> None:
    """"cup -> same place as the bowl": the place the bowl was asked to be, named in its stead."""
    for t in list(c.things):
        if t.kind != "object" or not _SAME_PLACE.search(c.text[:t.start]):
            continue
        where = [lit.split(",")[1].rstrip(")") for lit in r.true
                 if lit.startswith(("in(", "on(")) and lit.split("(")[1].split(",")[0] == t.name]
        if not where:
            continue
        c.things.remove(t)
        c.locs.append((t.start, "receptacle", where[-1]))
        for other in c.things:
            if other.kind in ("object", "pronoun") and other.loc is None:
                other.loc = f"receptacle:{where[-1]}"


def _run_together(text: str) -> int:
    """How many pairs of things a clause names side by side with nothing between ("fridge mug",
    "burner apple"): no request says two things that way ("the fridge door" is one thing)."""
    ms = [m for m in mentions(text) if m.kind in ("object", "receptacle", "appliance", "burner", "group")]
    return sum(1 for a, b in zip(ms, ms[1:]) if not text[a.end:b.start].strip())


def _pronoun_start(c: _Clause, pronoun: str) -> int:
    return next((t.start for t in c.things if t.kind == "pronoun" and t.name == pronoun), 0)


_STATE_WORD = re.compile(r"\b(open|opened|closed|shut|close)\b")


def _door_states(c: _Clause, doors: list[str]) -> dict[str, str | None]:
    """Each door's state in a clause that says both open and closed: the state word after the
    door's mention (before the next door), else the last one before it; ``None`` for a door said
    both open and closed."""
    marks = [(t.start, t.name) for t in c.things if t.kind == "receptacle" and t.name in doors]
    words = [(m.start(), "open" if m.group(1).startswith("open") else "closed")
             for m in _STATE_WORD.finditer(c.text)]
    out: dict[str, str | None] = {}
    for i, (pos, name) in enumerate(marks):
        end = marks[i + 1][0] if i + 1 < len(marks) else len(c.text)
        after = [w for p, w in words if pos < p < end]
        before = [w for p, w in words if p < pos]
        state = after[0] if after else (before[-1] if before else None)
        if state is None:
            continue
        if name in out and out[name] != state:
            out[name] = None
        elif name not in out:
            out[name] = state
    return out


def _objects_at(facts: np.ndarray, receptacle: str) -> list[str]:
    facts = np.asarray(facts, dtype=bool)
    kind = receptacle_spec(receptacle).kind
    out = []
    for o in OBJECTS:
        key = f"{'in' if kind is ReceptacleKind.CONTAINER else 'on'}({o.name},{receptacle})"
        if facts[FACT_INDEX[key]]:
            out.append(o.name)
    return out


__all__ = ["RulesGrounder", "correct_typos", "parse_clause", "plain_request", "split_clauses",
           "tidy_phrases"]
