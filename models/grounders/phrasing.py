"""Saying a request plainly, before the ``rules`` grounder parses it.

:func:`plain_request` sets aside what asks for nothing (politeness, greetings and sign-offs,
hedges, a relayed message's "Mum says", a work order's heading, a speaker's fillers) and says
paraphrases plainly ("give the mug a wash": wash the mug; "the mug is to be cleaned": it should
be; "shouldn't be anywhere but the fridge": in the fridge; "neither ... nor ...": both not), and
applies a speaker's self-corrections ("in the drawer, no wait, I mean the fridge").
:func:`correct_typos` reads a word one edit from exactly one of the kitchen's nouns as that noun.
Every pattern is over the kitchen's words and English; none reads a task.
"""

from __future__ import annotations

import re
from functools import lru_cache

from uamcts.models.grounders.lexicon import mentions, stem
from uamcts.domain.vocabulary import OBJECTS, RECEPTACLES

_WORD_RE = re.compile(r"[a-z0-9]+")
#: the words a switch or a door takes after it ("turn it on", "leave it open")
PARTICLES = frozenset(("on", "off", "up", "away", "out", "down", "back", "running", "open",
                       "closed", "shut", "going", "inside"))

# -- framing, paraphrase and typos ---------------------------------------------------------
#: polite framing, hedges, thanks and list markers: they ask for nothing, and some carry a "not"
#: ("if you don't mind") that must not negate the request beside them
_FRAMES = re.compile(
    r"\b(?:would|could|can|will) you (?:please |kindly |just )?(?:mind(?: terribly| very much)?|"
    r"be (?:so |very |really )?(?:kind|good|nice|sweet)(?: enough)?(?: as)?(?: to)?|"
    r"be a (?:dear|star|love)(?: and)?)\b|"
    r"\bif you (?:do not|would not|will not|would|could|can|be)? ?(?:mind|be so (?:kind|good)|"
    r"so (?:kind|good)|please|would|could|can|be)\b(?!\s+(?:the|a|an|it|them)\b)|"
    r"\bif (?:it |that )?(?:is |would be |will be |be )?(?:no|not too much|not any) (?:trouble|bother)\b|"
    r"\b(?:when|whenever) you (?:get|have|find) (?:a|the) (?:moment|minute|chance|second|sec)\b|"
    r"\bi (?:would |should )?be (?:really |very |so |most |ever so )?(?:grateful|thankful|glad) "
    r"if you (?:could|would|can|will|made sure|make sure)?\b|"
    r"\bi (?:was )?wonder(?:ing)? if you (?:could|would|can|might)\b|"
    r"\bi (?:would |really )?appreciate (?:it )?if\b|\bi am afraid\b|\bi afraid\b|"
    r"\bthank(?:s| you)(?: (?:so|very) much| a lot| ever so much| kindly)?\b|\bthx\b|\bcheers\b|"
    r"(?<=,) ?(?:dear|love|mate|my dear)\b(?= ?[,.?!]|$)|"
    r"\b(?:last )?step (?:\d+|one|two|three|four|five|six|seven|eight|nine|ten)\b|"
    r"\blast step\b|\blastly\b|(?:^|(?<=[.;!?:]) )last\b(?= ?,| \w)|"
    r"\bgo (?:a)?round\b(?= \w+ing\b)|"
    r"\b(?:up)?on completion\b|\bper (?:the|our|my|your) (?:brief|discussion|conversation|last (?:message|email)|"
    r"request|email|call|meeting)\b|\bin addition\b|\badditionally\b|\bto wrap (?:this|it|things) up\b|"
    r"\b(?:as|for) (?:a )?follow(?: |-)?up\b|\bgoing forward\b|\bat your (?:earliest )?convenience\b|"
    r"\bwhen (?:it is |that is )?complete(?:d)?\b|\bby the time you (?:are )?"
    r"(?:finished|done)\b|"
    r"(?<=,) ?(?:(?:cool|sweet|perfect|easy|great|awesome|got it|you know|ok|okay|nice|sorted|cheers|"
    r"thanks man|thanks mate|man|dude|mate|buddy) ?)+\b(?= ?[,.?!]|$)|"
    r"(?:^|(?<=[.;!?] ))(?:okay|ok|alright|so|yeah|well|like|hey)(?:,? (?:so|like|dude|man|yeah|then))*\b,?|"
    # the sign-offs and greetings of a kitchen's calls and of a letter
    r"\bheard\b(?= ?[?!.,]|$)|\byes,? chef\b|\bbehind\b(?= ?[!.]|$)|(?:^|(?<=[.;!?] ))(?:go,? )*go\b(?= ?[!.]|$)|"
    r"(?:^|(?<=[.;!?,] ))(?:hello|hi|hey|good (?:day|morning|afternoon|evening)|dear (?:robot|sir|madam|friend|all|"
    r"team|everyone|colleagues))\b|"
    r"\b(?:many|kind|best|warm) (?:thanks|regards|wishes)\b|\bregards\b|\bin advance\b|"
    r"\bi (?:would |want to |wish to )?(?:like to |kindly |want to )?ask (?:you )?(?:for )?(?:one|a) "
    r"(?:small |little )?(?:thing|favou?r)\b|\bi (?:kindly )?(?:ask|request)(?: you)?(?: that| to)?\b|"
    r"\bplease you\b(?= \w)|"
    # the end state wished for: "when I get back I'd like to find ..."
    r"\bwhen i (?:get|come|walk|am|arrive|return|m)?\s?(?:back|home|in|here)\b|"
    r"\bi (?:would )?(?:like|love|want|wish|expect|hope)(?= (?:to )?(?:find|see|walk in|come home)\b)|"
    r"\b(?:to )?(?:find|see|walk in to|come home to|come back to)(?= (?:the|a|an|my|every|all|both)\b)")
#: "every appliance, the hob included, off": an aside inside the phrase
_INCLUDED = re.compile(r",\s*(?:the |that |including the )?[a-z ]{1,25}? included\s*,")
#: "every appliance, the left burner too, off": an aside inside "every ..."
_ALL_TOO = re.compile(r"\b((?:every|all|each)(?: the)? (?:appliances?|doors?|switch(?:es)?)|everything),\s*"
                      r"(?:the |that |even the |including the )?[a-z ]{1,25}?(?: included| too| as well)\s*,")
_SINGLE = re.compile(r"\b(every|each|any|a) single\b")
#: "all appliances, including both burners, are off": an aside inside the phrase
_INCLUDING = re.compile(r"\b((?:every|all|each)(?: the)? (?:appliances?|doors?|switch(?:es)?)|everything),\s*"
                        r"including (?:the |both |that )?[a-z ]{1,25}?\s*,")
#: the switch's words said as its verb: "off everything", "on the tap" (Singaporean, Nigerian,
#: Indian English), at the start of a clause ("on" only before the tap or the microwave: "wash the
#: pan, on the right ring" puts it there)
_SWITCHABLE = (r"(?:the |that |both |all |every )?(?:tap|faucet|water|microwave|stove|cooker|burners?|"
               r"hobs?|rings?|(?:left|right)(?: hand)? (?:burner|hob|ring)|appliances?|everything|all)")
_OFF_ON_VERB = re.compile(rf"(^|[,;:.!?-] ?|\bthen |\band then |\bafter that |\band )(off) (?={_SWITCHABLE}\b)|"
                          rf"((?:^|[.;!?] ?|\bthen |\band then |\bafter that )(?:please |kindly )?)(on) (?=(?:the |that )?(?:tap|faucet|water|microwave|fridge|refrigerator|ref)\b)")
#: "close the tap", "open the stove" (Filipino, Indian, French speakers' English): a switch that
#: has no door is opened by switching it on and closed by switching it off; "the tap left open"
_DOORLESS_SWITCH = (r"(?:the |that |both |all |every )?(?:tap|faucet|water|stove|cooker|burners?|hobs?|gas|"
                    r"(?:left|right)(?: hand)? (?:burner|hob|ring))\b(?! door)")
_CLOSE_SWITCH = re.compile(rf"\b(?:close|closes|closed|closing|shut|shuts|shutting)(?= {_DOORLESS_SWITCH})")
_OPEN_SWITCH = re.compile(rf"\b(?:open|opens|opened|opening)(?= {_DOORLESS_SWITCH})")
#: "the tap, the microwave and the right burner must all be off": the list's own state, not a
#: placement ("must")
_LISTED_SWITCHES_STATE = re.compile(
    r"\b(tap|faucet|water|microwave|burners?|hobs?|rings?|stove|cooker|gas|fires?)\s+"
    r"(?:must|should|needs? to|have to|has to|will|are to|is to)\s+(?:all |both )?(?:be\s+)?"
    r"(?=(?:left |kept )?(?:switched |turned )?(?:off|on)\b)")
#: "make sure the tap, the microwave and both rings are off": the list is the subject of its own
#: state, not the object of "make"
_SURE_LIST = re.compile(r"\b(?:make sure|ensure|check)(?: that)? (?=(?:the |both )?(?:tap|faucet|water|microwave|stove|"
                        r"cooker|hobs?|burners|rings|gas|(?:left|right)(?: hand)? (?:burner|ring|hob))\b[^.;!?:]*?,"
                        r"[^.;!?:]*\b(?:are|is)\b)")
_SWITCH_LEFT = re.compile(r"\b((?:the |that )?(?:tap|faucet|water)(?: (?:is|left|kept|stays|remains|still))?) "
                          r"(open|closed|shut)\b")
#: "cut off the water", "cut everything off", "cut it on" (American Southern): switching, where the
#: thing cut is a switch (a slice cut off the loaf is no switch)
_CUT_SWITCH = re.compile(rf"\bcut(?:s|ting)? (off|on) (?={_SWITCHABLE}\b)")
_CUT_THING_SWITCH = re.compile(rf"\bcut(?:s|ting)? ({_SWITCHABLE}|it|them) (off|on)\b")
_IS_CUT = re.compile(r"\b(everything|all|it all)(?:'s| is| are)? cut (off|on)\b")
#: "leave her lit", "set her on the ring": a thing called "she", as sailors and cooks do
_SHE_THING = re.compile(r"\b(leave|keep|set|put|get|have|scrub|wash|stow) her\b(?= (?:lit|on|off|running|going|"
                        r"clean|in|on|onto|down|up)\b)")
#: "if all the doors were closed": as a wish, what should be
_WERE_AS_WISH = re.compile(r"\b((?:all|every|each|both) (?:the |of the )?(?:doors?|appliances?|burners?|"
                           r"rings?|switch(?:es)?)|everything) were\b")
#: "please see that", "check that", "see to it that", "be sure": what the request must make true
_SEE_THAT = re.compile(r"\b(?:(?:please )?(?:see|check|confirm|make certain)(?: to it)? that|"
                       r"be (?:sure|certain) (?:that )?)")
#: "a good wash", "a proper scrub": the noun of an action, said with its adjectives
_ACTION_NOUN = (r"an? (?:(?:good|proper|quick|thorough|nice|little|careful|decent|real) )*"
                r"(wash|scrub|rinse|clean|wipe|warm|chill|heat)\b")
#: "give the mug a good wash": the noun of the action is its verb
_GIVE_A = re.compile(rf"\bgiv(?:e|es|ing|en) (.{{1,30}}?) {_ACTION_NOUN}")
#: "under the tap": how it is washed, no place
_UNDER_TAP = re.compile(r"\bunder (?:the |some )?(?:running )?(?:tap|faucet|water)\b")
#: a noun that is a verb too: "slice in the fridge" (no object after the verb) is the slice
_NOUN_VERB = re.compile(r"(^|[,;:.] ?|\band |\bthen )(slice|piece)s? (?=(?:in|into|on|onto|to|goes|"
                        r"go|should|must|needs)\b)")
#: a message relayed: "Mum says", "Sam asked me to tell you that", "he said", "she also wants" is kept
_RELAYED = re.compile(r"\b(?:(?:[a-z]+ ){0,2}?(?:says|said|asked me|wanted me|told me|tells me|asks|asked)"
                      r"(?: to (?:tell|let|ask|remind|warn) you(?: know)?| to pass (?:it |this )?(?:along|on))?"
                      r"(?: that| to)?|(?:he|she|they) (?:also )?(?:said|says)(?: that)?)\b(?! (?:the|a|an) "
                      r"(?:recipe|note|label|box)\b)")
#: "Work order:", "Required end state:": a heading naming nothing in the kitchen
_HEADING = re.compile(r"(^|[.;!?] )(?:[a-z]+ ){0,3}(?:order|state|procedure|ticket|task|job|request|"
                      r"instructions?|note|to do|todo|spec|target|goal|summary|mission|execution|objective|"
                      r"action|tasking|requirements?|end result|intent)\s*:\s*")
#: an operation order's "SITUATION: mug dirty." (its background): how things are now, up to the
#: next heading, no request
_SITUATION = re.compile(r"(^|[.;!?] )(?:situation|background|context|current state|status|as things stand)"
                        r"\s*:[^:]*?(?=(?:^|[.;!?] )[a-z]+(?: [a-z]+){0,2}\s*:|$)")
#: a work order's "is to be washed", "are to go": what should be
_IS_TO = re.compile(r"\b(?:is|are) to (?=be\b|go\b|remain\b|stay\b|end\b|sit\b)")
#: "piping hot", "ice cold", "spotlessly clean": the state itself
_INTENSIFIED = re.compile(r"\b(?:piping|scalding|boiling|steaming|ice|icy|stone|freezing|really|nice and|"
                          r"spotlessly|squeaky) (hot|cold|clean|warm|chilled)\b")
#: "hot and cold at the same time": a time, not a thing
_AT_ONCE = re.compile(r"\b(?:at the same time|at one and the same time|simultaneously)\b")
#: "the mug needs a proper wash": it needs washing
_NEEDS_A = re.compile(rf"\b(needs?|wants?|could do with|could use|requires?) {_ACTION_NOUN}")
#: "one slice is to be cut from the bread": a slice from the bread
_SLICE_CUT = re.compile(r"\b(a|one|1) (slice|piece) (?:should be |is |to be |was |being |has been )?(?:cut |taken |"
                        r"sliced )(off|from) (?:the |that |this )?(loaf|bread|tomato)\b")
#: a speaker correcting themselves: "in the drawer, no wait, I mean the fridge"
_CORRECTION = re.compile(r",?\s*\b(?:no,? wait|no,? sorry|sorry,? no|no,? i mean|sorry,? i mean|or rather|"
                         r"make that|no,? actually|actually no|scratch that|wait,? no)\b,?\s*(?:i mean,?\s*)?")
#: restating the same thing: "the bread, uh, the loaf I mean"
_RESTATED = re.compile(r",?\s*\bi mean\b,?")
_PREPOSITIONS = frozenset(("in", "into", "on", "onto", "to", "inside", "at"))


def _self_corrected(text: str) -> str:
    """The text as the speaker meant it: what a correction replaces is dropped ("put it in the
    drawer, no wait, I mean the fridge" puts it in the fridge); "I mean" alone restates."""
    for _ in range(4):
        m = _CORRECTION.search(text)
        if m is None:
            break
        after = [x for x in mentions(text[m.end():])]
        before = [x for x in mentions(text[:m.start()])]
        start = None
        if after:
            same = [x for x in before if _kind_class(x.kind) == _kind_class(after[0].kind)]
            if same and len(_WORD_RE.findall(text[same[-1].end:m.start()])) <= 2:
                start = same[-1].start
        if start is None:
            # "on the right, no sorry, the left burner": back to the preposition
            words = list(_WORD_RE.finditer(text[:m.start()]))[-4:]
            cut = [w for w in words if w.group(0) in _PREPOSITIONS]
            start = cut[-1].end() if cut else (words[-1].start() if words else m.start())
        text = text[:start] + " " + text[m.end():]
    text = re.sub(r"\b(the|a|an|that|this) +(?:the|a|an|that|this)\b", r"\1", text)
    return _RESTATED.sub(" ", text)


def _kind_class(kind: str) -> str:
    return "place" if kind in ("receptacle", "burner", "group", "appliance") else kind


#: "neither the cup nor the bowl should ...": both should not
_NEITHER_NOR = re.compile(r"\bneither (.{1,40}?) nor (.{1,40}?) (should|must|can|will|is|are|ought to|needs to|need to)(?! not)\b")
_NEITHER = re.compile(r"\bneither (?:of them |of those |of those two |of the two |one )?(should|must|is|are|"
                      r"will|ought to)(?! not)\b")
#: "shouldn't be anywhere but the fridge": in the fridge
_ONLY_THERE = re.compile(r"\b(should|must|can|will|is|are|ought to)? ?not (?:be |end up |go |stay |sit )?"
                         r"(?:left )?anywhere (?:but|except|other than|apart from|besides|else than)"
                         r"(?: in| on| inside| at)? ")
_BUT_THERE = re.compile(r"\banywhere (?:but|except|other than|apart from) (?:in |on |inside |at )?")
#: "shouldn't be out of the cabinet": in it
_NOT_OUT_OF = re.compile(r"\b(should|must|is|are|will)? ?not (?:be |end up |stay |sit )?(?:left )?out of\b")
#: "isn't dirty", "shouldn't still be dirty", "not left dirty": clean
_NOT_DIRTY = re.compile(r"\b(should|must|is|are|will|ought to)? ?not (?:still |be |end up |be left |"
                        r"be still |left |stay |remain )*(?:dirty|filthy|grimy|unwashed)\b")
#: "the apple cold and hot both": two states asked of one thing, "both" said after them (as a
#: pronoun it would take the second state away from the thing)
_STATE_WORD = r"(hot|warm|cold|chilled|cool|clean|washed|sliced)"
_STATES_BOTH = re.compile(rf"\b{_STATE_WORD} and {_STATE_WORD} both\b")
#: "the knife which is in the drawer:": where a thing is now, not where it must go
_WHERE_NOW = re.compile(r"\b(?:which|that) (?:is|are|was|were|sits|lies|stands) (?:now |currently |still |"
                        r"already )?(?:in|on|inside|at) (?:the |a )?(?:[a-z]+ ){0,2}?[a-z]+(?= ?[,:;.]|$)")
#: "left not in order": a state of the kitchen, no place
_IN_ORDER = re.compile(r"\b(?:not |out of )?in (?:good |proper )?order\b(?! to\b)")
#: chat fillers and politeness particles that carry no request ("lowkey need ...", "ngl", "no
#: cap", Filipino "po"): cut, so the clause reads from its verb
_FILLERS = re.compile(r"\b(?:lowkey|highkey|ngl|tbh|no cap|fr fr|fr|lol|lmao|po|ha|haha)\b")
#: "shut all the doors - fridge, drawer, microwave, cabinet", "all appliances (tap, microwave,
#: both burners) off", "shut the lot: ...": the doors and switches listed after the words for all
#: of them are those, not places
_LISTED = (r"(?:the |both )?(?:fridge|refrigerator|frig|frigo|ref|drawer|microwave|micro wave|micro|cabinet|"
           r"cupboard|tap|faucet|water|stove|cooker|hobs?|burners|rings|gas|"
           r"(?:left|right)(?: hand)? (?:burner|ring|hob|fire)|left and right (?:burners|rings|hobs))(?: doors?)?")
_ALL_LISTED = re.compile(rf"\b((?:all|every|each)(?: of)?(?: the)? (?:doors?|appliances?|switch(?:es)?)|the lot)"
                         rf"\s*[,:;(-]?\s*{_LISTED}(?:\s*(?:,|and|&|\+|/)\s*{_LISTED}){{1,}}\s*,?"
                         rf"(?=\s*(?:,|and\b|an\b|then\b|$|[.;!?]|(?:are |is |must be |should be )?(?:switched |turned )?(?:off|on|closed|shut|open)\b))")
#: words a typo may be corrected to, and words that are read already (never corrected)
_TYPO_AFTER = frozenset(("the", "a", "an", "my", "your", "our", "in", "into", "on", "onto", "to",
                         "from", "of", "that", "this", "clean", "hot", "cold"))


#: words of the phrases that are no noun to correct to ("counter *beside* the sink")
_NOT_NOUNS = frozenset(("beside", "next", "near", "above", "over", "nearest", "closest", "hand",
                        "unit", "water", "ring", "plate", "waste", "kitchen", "coffee", "frying",
                        "cutlery", "piece", "oven"))
#: English words one edit from a kitchen noun: a word, not a typo ("the garage", "a cable")
_NOT_TYPOS = frozenset(("garage", "cable", "fable", "sable", "gable", "pink", "link", "rink",
                        "wink", "mink", "zinc", "sing", "sine", "break", "breed", "broad", "tread",
                        "dread", "bread", "ample", "apply", "maple", "fridges", "grass", "class",
                        "brass", "glade", "bland", "blame", "blaze", "trace", "track", "thrash",
                        "basis", "raisin", "booker", "hooker", "tables", "stable",
                        "stone", "stoves", "store", "stole", "strove", "burger", "drawn", "drawl",
                        "knives", "spongy", "tomb", "mugs", "bowel", "bowls", "howl", "fowl",
                        "cupboards", "hobo", "dusting"))


@lru_cache(maxsize=1)
def _nouns_and_known() -> tuple[frozenset[str], frozenset[str]]:
    from uamcts.models.grounders import lexicon as lx

    words: set[str] = set()
    for table in (lx.OBJECT_PHRASES, lx.RECEPTACLE_PHRASES, lx.APPLIANCE_PHRASES):
        for phrases in table.values():
            for ph in phrases:
                words.update(ph.split())
    for spec in list(OBJECTS) + list(RECEPTACLES):
        words.update(spec.text.split())
    known = set(words) | set(lx.STOPWORDS) | set(lx.ADJECTIVES) | set(lx.NEGATIONS)
    known |= {w for ws in lx.VERBS.values() for w in ws} | set(PARTICLES) | set(_NOT_TYPOS)
    nouns = {w for w in words if len(w) >= 4} - set(lx.STOPWORDS) - _NOT_NOUNS
    return frozenset(nouns), frozenset(known)


def _edit1(a: str, b: str) -> bool:
    """Within one edit (a letter inserted, dropped, changed, or two neighbours swapped)."""
    if a == b or abs(len(a) - len(b)) > 1:
        return False
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return len(diff) == 1 or (len(diff) == 2 and diff[1] == diff[0] + 1
                                  and a[diff[0]] == b[diff[1]] and a[diff[1]] == b[diff[0]])
    if len(a) > len(b):
        a, b = b, a
    return any(b[:i] + b[i + 1:] == a for i in range(len(b)))


def correct_typos(text: str) -> tuple[str, int]:
    """A word this grounder does not know, where a noun stands (after the, in, on, ...), and one
    edit from exactly one of the kitchen's nouns is read as that noun ("the frige", "the dinning
    table"); the text and how many words were corrected."""
    nouns, known = _nouns_and_known()
    words = list(_WORD_RE.finditer(text))
    out, pos, n = [], 0, 0
    for i, w in enumerate(words):
        word = w.group(0)
        if (len(word) < 4 or word in known or i == 0 or words[i - 1].group(0) not in _TYPO_AFTER
                or stem(word) in known or word.rstrip("s") in known):
            continue
        near = [x for x in nouns if x[0] == word[0] and _edit1(word, x)]
        if len(near) > 1:
            # "frige": one edit from "fridge" and from "frig", two words for one thing
            named = {m.name for x in near for m in mentions(x)}
            near = sorted(near, key=len)[-1:] if len(named) == 1 else near
        if len(near) != 1:
            continue
        out.append(text[pos:w.start()] + near[0])
        pos = w.end()
        n += 1
    out.append(text[pos:])
    return "".join(out), n


def plain_request(text: str) -> str:
    """A normalised instruction with its framing cut (politeness, hedges, thanks, step numbers)
    and its paraphrases said plainly ("give it a wash": wash it; "see that": make sure)."""
    text = _GIVE_A.sub(r"\2 \1", text)
    text = _SINGLE.sub(r"\1", text)
    text = _INCLUDING.sub(r"\1 ", text)
    text = _CLOSE_SWITCH.sub("switch off", text)
    text = _OPEN_SWITCH.sub("switch on", text)
    text = _SURE_LIST.sub("", text)
    text = _LISTED_SWITCHES_STATE.sub(r"\1 ", text)
    text = _SWITCH_LEFT.sub(lambda m: f"{m.group(1)} {'on' if m.group(2) == 'open' else 'off'}", text)
    text = _CUT_SWITCH.sub(r"switch \1 ", text)
    text = _CUT_THING_SWITCH.sub(r"switch \1 \2", text)
    text = _IS_CUT.sub(r"\1 switched \2", text)
    text = _OFF_ON_VERB.sub(lambda m: f"{m.group(1) or m.group(3)}switch {m.group(2) or m.group(4)} ", text)
    text = _WERE_AS_WISH.sub(r"\1 should be", text)
    text = _SHE_THING.sub(r"\1 it", text)
    text = _INCLUDED.sub(" ", text)
    text = _ALL_TOO.sub(r"\1 ", text)
    text = _FRAMES.sub(" , ", text)
    text = _SEE_THAT.sub(" make sure ", text)
    text = _UNDER_TAP.sub(" ", text)
    text = _NOUN_VERB.sub(r"\1the \2 ", text)
    text = _self_corrected(text)
    text = _RELAYED.sub(" ", text)
    text = _SITUATION.sub(r"\1", text)
    text = _HEADING.sub(r"\1", text)
    text = _IS_TO.sub("should ", text)
    text = _NEEDS_A.sub(r"\1 \2", text)
    text = _INTENSIFIED.sub(r"\1", text)
    text = _AT_ONCE.sub(" ", text)
    text = _SLICE_CUT.sub(r"\1 \2 \3 the \4", text)
    text = _NEITHER_NOR.sub(r"\1 and \2 \3 not", text)
    text = _NEITHER.sub(r"both \1 not", text)
    text = _ONLY_THERE.sub(r"\1 in ", text)
    text = _BUT_THERE.sub(" in ", text)
    text = _NOT_OUT_OF.sub(r"\1 in", text)
    text = _NOT_DIRTY.sub(r"\1 clean", text)
    text = _STATES_BOTH.sub(r"both \1 and \2", text)
    text = _WHERE_NOW.sub(" ", text)
    text = _IN_ORDER.sub(" ", text)
    text = _FILLERS.sub(" ", text)
    text = _ALL_LISTED.sub(r"\1 ", text)
    return " ".join(text.split())


__all__ = ["PARTICLES", "correct_typos", "plain_request"]
