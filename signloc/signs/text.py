"""Text rules for sign lines: what is a destination name and what is not (no map needed).

Real signs carry more than destination names: distances and walking times ("2 km",
"30 min", "0.2"), route and floor numbers, prices, dates, adverts and prohibitions,
translations of the name in other scripts, "You are here" markers. These rules are
language-light (Latin script first, a few common words in English, French, German and
Spanish) and shared by the offline parser and the evaluation, so that both see a
label the same way.
"""

from __future__ import annotations

import re
import unicodedata

#: A distance or a walking/driving time, with its unit (the value is kept as metadata).
_MEASURE = re.compile(
    r"(?<![\w])(\d+\s*h\s*\d{1,2}(?:\s*(?:mins?|minutes?))?|"  # hiking times: "1 h 30", "2h15", "1 h 30 min"
    r"\d+(?:[.,]\d+)?\s*(?:km|m|mi|ft|yds?|mins?|minutes?|h|hrs?|hours?|sec|s)\.?)(?![\w])",
    re.IGNORECASE)
#: A bare decimal number at either end of a line: finger-post distances ("0.2", "1,5").
_BARE_DISTANCE = re.compile(r"^\s*\d+[.,]\d+\s+|\s+\d+[.,]\d+\s*$")
#: "You are in ZONE F", "Vous êtes à la Gare", "Sie sind in Halle 3": the place named is here.
_YOU_ARE_IN = re.compile(
    r"^\s*(?:you\s+are\s+(?:in|at|on)|vous\s+(?:ê|e)tes\s+(?:à|a|au|aux|en|dans)|"
    r"sie\s+sind\s+(?:in|im|am|an|auf)|usted\s+est(?:á|a)\s+en|est(?:á|a)s\s+en)\s+(?:the\s+|la\s+|le\s+|l')?(.+)$",
    re.IGNORECASE)
#: Markers that say "this is where you stand" and name no place themselves.
HERE_MARKERS = frozenset({
    "you are here", "vous etes ici", "sie sind hier", "usted esta aqui", "estas aqui", "current location",
    "you are here.", "here",
})
#: Words that mark a line as an advert, notice or prohibition rather than a destination.
_NOT_DESTINATION = frozenset({
    "sale", "off", "discount", "season", "promotion", "promo", "open", "closed", "opening", "hours",
    "limit", "speed", "no", "not", "prohibited", "forbidden", "interdit", "verboten", "only",
    "take", "out", "menu", "price", "free", "new", "special", "offer", "welcome", "thank", "thanks",
    "twinned", "with", "caution", "warning", "danger", "attention", "keep", "please", "smoking",
    "entry", "stop", "push", "pull", "cctv", "camera", "coming", "soon", "route", "rte", "floor", "level",
    # prohibitions and door lettering ("AUTHORISED PERSONNEL ONLY", "FIRE DOOR KEEP SHUT",
    # "CAUTION WET FLOOR", "CCTV IN OPERATION"): none of them alone names a place
    "authorised", "authorized", "unauthorised", "unauthorized", "personnel", "staff", "private",
    "automatic", "shut", "enter", "clear", "fire", "extinguisher", "alarm", "hose", "operation", "wet", "slippery",
    "mind", "step", "beware", "do", "must", "wait", "priority", "seating", "order", "use",
    "daily",
})
#: Day names: notice words only beside another word or a time ("Mon-Fri 9-17", "Sat 10-16");
#: alone, "Sun" or "Wed" may be a name.
_DAYS = frozenset({"mon", "tue", "wed", "thu", "fri", "sat", "sun"})
#: Small words a notice's phrase is made of besides its notice words ("CCTV in operation").
_NOTICE_FILLERS = frozenset({"in", "at", "on", "to", "is", "are", "be", "this", "all", "a", "an", "you", "your",
                             "by", "here"})
#: Whole lines that are notices even though each word could be part of a name.
_NOT_DESTINATION_LINES = frozenset({
    "take out", "take away", "no entry", "no smoking", "speed limit", "twinned with", "open",
    "closed", "exit only", "staff only", "push", "pull", "sale",
    "fire door keep shut", "fire door keep closed", "keep door closed", "automatic door", "fire door",
    "mind the gap",
})
#: Short names that are real destinations although they have few letters.
SHORT_DESTINATIONS = frozenset({"wc", "atm", "bar", "spa", "zoo", "gym", "bus", "car", "gare", "lab", "inn"})
#: Words that begin the second row of a name but hardly a name of their own.
_CONTINUING = frozenset({
    "of", "and", "for", "de", "du", "des", "d'", "et", "und", "von", "zum", "zur", "am", "im", "del", "della",
    "y", "e", "di", "&", "-", "/",
})
_CONNECTORS = frozenset({
    "of", "and", "the", "for", "de", "du", "des", "la", "le", "les", "et", "d'", "l'", "der", "die", "das",
    "und", "am", "im", "zum", "zur", "von", "del", "y", "e", "di", "&", "-", "/",
})


def is_latin_letter(ch: str) -> bool:
    """Whether a character is a letter of the Latin script (accents included)."""
    if not ch.isalpha():
        return False
    if ch.isascii():
        return True
    try:
        return "LATIN" in unicodedata.name(ch)
    except ValueError:
        return False


def is_foreign_letter(ch: str) -> bool:
    """Whether a character is a letter of another script than Latin (CJK, Hangul, Thai,
    Cyrillic, Devanagari, ...); signs like "º" or "ª" are not."""
    o = ord(ch)
    return ch.isalpha() and o >= 0x370 and not 0x1E00 <= o <= 0x1EFF and not is_latin_letter(ch)


def latin_share(text: str) -> float:
    """Share of the letters of `text` that are not of another script (1.0 with no letters)."""
    letters = [c for c in text if c.isalpha()]
    if not letters:
        return 1.0
    return 1.0 - sum(is_foreign_letter(c) for c in letters) / len(letters)


def latin_part(text: str) -> str:
    """The Latin-script words of a bilingual line ("서울 Seoul" → "Seoul", "Hall A / 展览馆A"
    → "Hall A"); the text unchanged when it has no Latin word (a sign in one other script)."""
    segments = [s.strip() for s in re.split(r"\s+/\s+|\s*/\s*(?=[^\x00-\x7f])|(?<=[^\x00-\x7f])\s*/\s*", text)]
    for seg in segments:
        words = [w for w in seg.split() if latin_share(w) >= 0.99 and any(c.isalnum() for c in w)]
        if words and any(is_latin_letter(c) for w in words for c in w):
            return " ".join(words)
    return text.strip()


def strip_measures(text: str) -> tuple[str, list[str]]:
    """(text without distances and times, the measures removed): "Seoul 56Km" → ("Seoul", ["56Km"])."""
    found = [m.group(1).strip() for m in _MEASURE.finditer(text)]
    out = _MEASURE.sub(" ", text)
    bare = _BARE_DISTANCE.findall(out)
    found += [b.strip() for b in bare]
    out = _BARE_DISTANCE.sub(" ", out)
    return " ".join(out.split()), found


def place_here(text: str) -> str | None:
    """The place a "You are in ZONE F" line names ("ZONE F"), else None."""
    m = _YOU_ARE_IN.match(text)
    if not m:
        return None
    place = m.group(1).strip(" .:!")
    return place or None


def is_here_marker(text: str) -> bool:
    """Whether a line only says "You are here" (and names no place)."""
    return _fold(text) in HERE_MARKERS


def _fold(text: str) -> str:
    t = unicodedata.normalize("NFKD", text)
    t = "".join(c for c in t if not unicodedata.combining(c)).lower()
    return " ".join(re.sub(r"[^\w'&/-]+", " ", t).split())


def not_a_destination(text: str) -> str | None:
    """Why a line is not a destination name (None when it may be one).

    Lines that are mostly digits and symbols (floor and route numbers, dates, prices,
    unit numbers), percentages and prices, notices and adverts ("SEASON OFF", "TAKE OUT",
    "SPEED LIMIT") and "You are here" markers are not destinations."""
    t = text.strip()
    letters = sum(c.isalpha() for c in t)
    alnum = sum(c.isalnum() for c in t)
    if alnum == 0:
        return "no text"
    if "%" in t or re.search(r"[$€£¥₩]", t):
        return "price or percentage"
    if letters <= 1 or letters < 0.4 * alnum:
        return "a number, not a name"
    folded = _fold(t)
    if folded in HERE_MARKERS:
        return "a 'you are here' marker"
    if folded in _NOT_DESTINATION_LINES:
        return "a notice"
    # "ROUTE7", "Level2": letters and digits glued by the OCR are two words
    words = [w for w in re.split(r"[\s/-]+|(?<=[a-z])(?=\d)|(?<=\d)(?=[a-z])", folded) if w]
    if words and all(w in _NOT_DESTINATION or w.isdigit() or w in _CONNECTORS or w in _NOTICE_FILLERS
                     or (w in _DAYS and len(words) > 1) for w in words):
        return "a notice or advert"
    if letters < 3 and folded.replace(" ", "") not in SHORT_DESTINATIONS:
        return "too short"
    return None


def continues(upper: str, lower: str) -> bool:
    """Whether `lower` reads as the second row of the name begun in `upper`: it starts
    in lower case or with a connector or bracket ("du PALAIS-ROYAL", "(South)"), is a
    list of unit numbers ("401, 402, 403"), or `upper` ends with a connector ("Museum of")."""
    lo, up = lower.strip(), upper.strip()
    if not lo or not up:
        return False
    first = lo.split()[0].lower()
    last = up.split()[-1].lower()
    if lo[0].islower() or lo[0] in "(&" or first in _CONTINUING or last in _CONNECTORS or up[-1] in "-&/,":
        return True
    return bool(re.fullmatch(r"[\dA-Z]{1,4}(?:\s*[,;/&]\s*[\dA-Z]{1,4})+|[A-Z]?\d{1,4}[A-Z]?", lo))


def label_forms(label: str) -> list[str]:
    """The forms an annotated or parsed label may be compared in: as written, without
    distances and times, and its Latin-script part (translations are one cue)."""
    forms = [label]
    stripped, _ = strip_measures(label)
    for f in (stripped, latin_part(label), latin_part(stripped)):
        if f and f not in forms:
            forms.append(f)
    return forms
