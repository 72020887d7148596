"""YARP Bottles in text form, as iolite's RPC ports speak them: ``[ack] (id 0)``.

A Bottle is a Python list. Its values are ``int``, ``float``, ``str`` (a word or a quoted
string), :class:`Vocab` (``[ack]``) and nested lists. :func:`parse` reads the text form and
:func:`to_text` writes it; ``parse(to_text(b)) == b`` for every Bottle made of these values.
"""

import math
import re


class Vocab(str):
    """A YARP vocab, written in brackets: ``[ack]``, ``[nack]``, ``[get]``."""

    def __repr__(self):
        return f"Vocab({str(self)!r})"


class BottleError(ValueError):
    """Text that is not a Bottle, with the position of the problem."""


_NUMBER = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|inf|nan)$")
_WORD = re.compile(r"[A-Za-z_/][^\s()\[\]\"]*$")


def parse(text: str) -> list:
    """The Bottle written in ``text``; raises :class:`BottleError` when it is malformed."""
    pos = 0
    n = len(text)

    def fail(why):
        raise BottleError(f"{why} at character {pos} of {text!r}")

    def values(closing):
        nonlocal pos
        out = []
        while True:
            while pos < n and text[pos].isspace():
                pos += 1
            if pos == n:
                if closing:
                    fail(f"missing {closing!r}")
                return out
            c = text[pos]
            if c == closing:
                pos += 1
                return out
            if c in ")]":
                fail(f"unexpected {c!r}")
            if c == "(":
                pos += 1
                out.append(values(")"))
            elif c == "[":
                end = text.find("]", pos)
                if end < 0:
                    fail("unclosed vocab")
                out.append(Vocab(text[pos + 1 : end]))
                pos = end + 1
            elif c == '"':
                pos += 1
                chars = []
                while True:
                    if pos == n:
                        fail("unclosed string")
                    c = text[pos]
                    if c == "\\" and pos + 1 < n:
                        nxt = text[pos + 1]
                        chars.append({"n": "\n", "t": "\t", "r": "\r"}.get(nxt, nxt))
                        pos += 2
                    elif c == '"':
                        pos += 1
                        break
                    else:
                        chars.append(c)
                        pos += 1
                out.append("".join(chars))
            else:
                start = pos
                while pos < n and not text[pos].isspace() and text[pos] not in "()[]\"":
                    pos += 1
                out.append(_atom(text[start:pos]))

    return values(None)


def _atom(word: str):
    """A bare word: an int, a float, or the word itself."""
    try:
        return int(word)
    except ValueError:
        pass
    if _NUMBER.match(word.lower()):
        return float(word)
    return word


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, Vocab):
        return f"[{v}]"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            return repr(v)
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        if _WORD.match(v) and not _NUMBER.match(v.lower()):
            return v
        escaped = v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(v, (list, tuple)):
        return "(" + to_text(v) + ")"
    raise TypeError(f"{v!r} ({type(v).__name__}) cannot go in a Bottle")


def to_text(bottle) -> str:
    """The text form of ``bottle`` (a list of values)."""
    return " ".join(_value_text(v) for v in bottle)


def is_ack(reply) -> bool:
    """Whether an RPC reply starts with ``[ack]`` (or ``ACK``/``ok``, as some modules say)."""
    return bool(reply) and str(reply[0]).lower() in ("ack", "ok")
