"""The voice vocabulary of a rig map: JSGF grammar, pronunciations, hypothesis -> command.

The paper (§4.1.5, §3.1) switches each configuration by its voice phrase and lets the animator speak
the animation functions: keyframe insertion and deletion, timeline moves, copy / paste of poses,
continuous recording, playing, and the rest-pose "reset" (§5.2).  :data:`COMMAND_PHRASES` is Waldo's
fixed list of those commands; every phrase maps onto a live-link command of docs/protocol.md.

Pronunciations come from the cmudict shipped with pocketsphinx.  A word it lacks is derived by the
first rule that applies, in this order (docs/speech.md):

1. a user dictionary (``--dict FILE``: ``word  PH ON ES`` per line);
2. Waldo's lexicon :data:`LEXICON` (``keyframe`` = K IY F R EY M, as platform-notes §8);
3. a compound of 2-3 cmudict words of at least 3 letters each (``toebone`` = ``toe`` + ``bone``),
   fewest parts first, then longest first part;
4. a short non-word (at most 4 letters, no vowel letter, e.g. ``bk``) is spelled letter by letter;
5. otherwise :class:`GrammarError` names the word and its phrase -- a phrase is never dropped.
"""
from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass, field

from waldo.assist.errors import UserError

#: the en-us acoustic model's phones (CMU ARPAbet without stress marks)
PHONES = frozenset("AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T "
                   "TH UH UW V W Y Z ZH".split())

#: Waldo's own pronunciations for words cmudict lacks
LEXICON = {"keyframe": "K IY F R EY M", "keyframes": "K IY F R EY M Z", "rigmap": "R IH G M AE P"}

_NUMBERS = {"two": 2, "five": 5, "ten": 10, "twenty four": 24}

#: phrase -> (live-link command, args).  "rewind" and
#: "begin recording" rather than "back" and "start recording": espeak-ng's en-gb voice got those right
#: 4/20 and 0/5 times, these 20/20 and 5/5 (docs/speech.md)
COMMAND_PHRASES = {
    "insert keyframe": ("keyframe", {}),
    "key rotation": ("keyframe", {"what": "rotation"}),
    "key location": ("keyframe", {"what": "location"}),
    "delete keys": ("delete_keys", {}),
    "delete all keys": ("delete_all", {}),
    "next frame": ("step_frame", {"n": 1}),
    "previous frame": ("step_frame", {"n": -1}),
    **{f"forward {w} frames": ("step_frame", {"n": n}) for w, n in _NUMBERS.items()},
    **{f"rewind {w} frames": ("step_frame", {"n": -n}) for w, n in _NUMBERS.items()},
    "first frame": ("first_frame", {}),
    "last frame": ("last_frame", {}),
    "copy pose": ("copy_pose", {}),
    "paste pose": ("paste_pose", {}),
    "paste mirrored": ("paste_pose", {"mirrored": True}),
    "begin recording": ("record", {"on": True}),
    "stop recording": ("record", {"on": False}),
    "play animation": ("play", {"on": True}),
    "stop animation": ("play", {"on": False}),
    "register": ("register", {}),
    "reset": ("register", {}),
}

_DIGITS = "zero one two three four five six seven eight nine".split()


class GrammarError(UserError):
    """A phrase that cannot be put in the grammar (one sentence naming it)."""


@dataclass(frozen=True)
class Command:
    """A recognised command: a live-link command name and its args (docs/protocol.md).

    A configuration switch is ``Command("configuration", {"name": <configuration name>}, phrase)``.
    """
    name: str
    args: dict
    phrase: str

    @property
    def configuration(self):
        """The configuration it switches to, or None."""
        return self.args["name"] if self.name == "configuration" else None

    def as_tuple(self):
        """``("configuration", name)`` for a switch, else ``(name, args)``."""
        return (self.name, self.configuration) if self.configuration else (self.name, dict(self.args))


@dataclass
class Grammar:
    """The vocabulary of one rig map.

    Attributes
    ----------
    commands : dict
        normalised phrase -> :class:`Command`.
    jsgf : str
        The JSGF grammar (one public rule, one alternative per phrase).
    dictionary : dict
        word -> list of pronunciations (phone strings), every word of every phrase.
    added : dict
        word -> (pronunciation, rule) for the words cmudict lacks.
    """
    commands: dict
    jsgf: str
    dictionary: dict
    added: dict = field(default_factory=dict)

    @functools.cached_property
    def spellings(self):
        """word -> other ways of writing what is said (:func:`spellings`), for a recogniser that writes
        words (Moonshine may write "main" for the rig's "mane", or "toe bone" for "toebone").  Made on
        first use: pocketsphinx never needs cmudict inverted."""
        return {w: sp for w in sorted(self.dictionary) if (sp := spellings(w, self.added.get(w)))}

    def parse(self, hypothesis):
        """The command a decoded hypothesis stands for, or None when it is not one whole phrase."""
        return self.commands.get(" ".join((hypothesis or "").split()))

    def dict_text(self):
        """The dictionary in pocketsphinx's format (``word PH ONES``, variants as ``word(2)``)."""
        lines = []
        for w in sorted(self.dictionary):
            for i, pron in enumerate(self.dictionary[w]):
                lines.append(f"{w if i == 0 else f'{w}({i + 1})'} {pron}")
        return "\n".join(lines) + "\n"


def normalise(phrase):
    """Lower-case words of a phrase; digits are spoken one by one (``arm 2`` -> ``arm two``)."""
    words = []
    for tok in re.findall(r"[a-z']+|[0-9]+", str(phrase).lower()):
        words += [_DIGITS[int(d)] for d in tok] if tok.isdigit() else [tok.strip("'")]
    return " ".join(w for w in words if w)


def cmudict_path():
    """The cmudict-en-us.dict that ships in the pocketsphinx wheel."""
    import pocketsphinx
    return os.path.join(pocketsphinx.get_model_path(), "en-us", "cmudict-en-us.dict")


def read_dictionary(path, words=None, check=False):
    """Pronunciations from a dictionary file (``word PH ONES``, ``word(2)`` variants).

    Parameters
    ----------
    path : str
        The file.
    words : set of str, optional
        Keep only these words (all when None).
    check : bool
        Refuse phones outside :data:`PHONES` (for user files).
    """
    out = {}
    try:
        with open(path, encoding="utf-8") as f:
            for n, line in enumerate(f, 1):
                parts = line.split()
                if not parts or parts[0].startswith("#"):
                    continue
                word = parts[0].lower()
                if word.endswith(")"):
                    word = re.sub(r"\(\d+\)$", "", word)
                if words is not None and word not in words:
                    continue
                if check and (len(parts) < 2 or set(p.upper() for p in parts[1:]) - PHONES):
                    bad = sorted(set(p.upper() for p in parts[1:]) - PHONES) or ["no phones"]
                    raise GrammarError(f"{path} line {n}: {word!r} has {', '.join(bad)}; use the phones "
                                       f"{' '.join(sorted(PHONES))}")
                out.setdefault(word, []).append(" ".join(parts[1:]).upper())
    except OSError as e:
        raise GrammarError(f"cannot read the pronunciation dictionary {path}: {e.strerror}") from None
    return out


@functools.lru_cache(maxsize=1)
def cmudict():
    """The whole of pocketsphinx's cmudict, word -> pronunciations (read once, about 0.3 s)."""
    return read_dictionary(cmudict_path())


@functools.lru_cache(maxsize=1)
def _by_pronunciation():
    """cmudict inverted: pronunciation -> the words spelled so (alphabetic words only)."""
    out = {}
    for w, prons in cmudict().items():
        if w.isalpha():
            for p in prons:
                out.setdefault(p, []).append(w)
    return out


def homophones(word):
    """cmudict's other words with a pronunciation of ``word`` ("mane" -> "main", "maine"), sorted."""
    inv = _by_pronunciation()
    return sorted({h for p in cmudict().get(word, []) for h in inv.get(p, ()) if h != word})


def spellings(word, rule=None):
    """Other ways of writing what ``word`` sounds like: its cmudict homophones; the parts of a compound
    ("toebone" -> "toe bone"); the capital letters of a word spelled letter by letter ("bk" -> "BK").

    ``rule`` is the word's entry in :attr:`Grammar.added` (None for a cmudict word).
    """
    if rule is None:
        return homophones(word)
    how = rule[1]
    if how.startswith("compound "):
        return [" ".join(how[len("compound "):].split(" + "))]
    if how.startswith("spelled "):
        return [word.upper()]
    return []


def _compound(word, known):
    """Split ``word`` into 2-3 known words of >= 3 letters (fewest parts, longest first part), or None."""
    def splits(rest, parts):
        if not rest:
            yield []
            return
        if parts == 0:
            return
        for i in range(len(rest), 2, -1):
            if rest[:i] in known and rest[:i] != word:
                for tail in splits(rest[i:], parts - 1):
                    yield [rest[:i]] + tail
    for n in (2, 3):
        for s in splits(word, n):
            if len(s) >= 2:
                return s
    return None


def build_grammar(rigmap_doc, user_dict=None):
    """The grammar and dictionary for a rig map's configuration phrases plus :data:`COMMAND_PHRASES`.

    Parameters
    ----------
    rigmap_doc : dict
        A validated ``waldo-rigmap`` document; each configuration's ``phrase`` (else its name) is spoken.
    user_dict : str, optional
        A pronunciation file that overrides cmudict (rule 1).

    Raises
    ------
    GrammarError
        Two configurations with the same phrase, a phrase equal to a command phrase, an empty phrase,
        or a word with no pronunciation.
    """
    commands = {p: Command(name, dict(args), p) for p, (name, args) in COMMAND_PHRASES.items()}
    owner = {p: f"the command {p!r}" for p in commands}
    for c in rigmap_doc["configurations"]:
        raw = c.get("phrase") or c["name"]
        phrase = normalise(raw)
        what = f"configuration {c['name']!r}"
        if not phrase:
            raise GrammarError(f"{what} has no speakable phrase ({raw!r}); give it one in the rig map")
        if phrase in owner:
            raise GrammarError(f"{what} has the phrase {phrase!r}, which is already {owner[phrase]}; "
                               "change one of them in the rig map")
        owner[phrase] = what
        commands[phrase] = Command("configuration", {"name": c["name"]}, phrase)
    words = {w for p in commands for w in p.split()}
    user = read_dictionary(user_dict, check=True) if user_dict else {}
    cmu = cmudict()
    dictionary, added = {}, {}
    for w in sorted(words):
        if w in user:
            dictionary[w] = user[w]
            added[w] = (user[w][0], f"user dictionary {user_dict}")
        elif w in cmu:
            dictionary[w] = cmu[w]
        elif w in LEXICON:
            dictionary[w] = [LEXICON[w]]
            added[w] = (LEXICON[w], "Waldo lexicon")
        elif (parts := _compound(w, cmu)) is not None:
            pron = " ".join(cmu[p][0] for p in parts)
            dictionary[w], added[w] = [pron], (pron, "compound " + " + ".join(parts))
        elif len(w) <= 4 and w.isalpha() and not re.search(r"[aeiouy]", w):
            pron = " ".join(cmu[ch][0] for ch in w)
            dictionary[w], added[w] = [pron], (pron, "spelled " + "-".join(w.upper()))
        else:
            phrase = next(p for p in commands if w in p.split())
            raise GrammarError(f"no pronunciation for the word {w!r} (in {owner[phrase]}, phrase {phrase!r}): "
                               f"give it in a dictionary file with --dict (a line '{w}  PH ON ES') or change "
                               "the phrase in the rig map")
    jsgf = ("#JSGF V1.0;\ngrammar waldo;\npublic <command> = "
            + "\n    | ".join(f"( {p} )" for p in commands) + " ;\n")
    return Grammar(commands, jsgf, dictionary, added)
