"""The code and the tests say what they do, not where the work came from.

Like python-control's docstring checks, read as text: no file under ``sysid/``, ``frf/`` or
``tests/`` refers to a tracker item ("issue 12", "issue #12", a bare "#12", "item 3", "the
issue's …"), to work notes ("work notes", "notes/", "../shared", "shared/notes", "the
brief's …"), to a work log ("an earlier session", "this session"), or leaves a "TODO(" /
"FIXME". A reason that matters goes into the code as the reason itself; a history goes
into ``docs/``.

The patterns are chosen so that the code's own words do not trip them: hex colours
("#000000", "#1f77b4"), pytest's ``scope="session"`` and "session-scoped" fixtures,
``start_new_session``, a ``todo`` list, "a wrapping issue".
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("sysid", "frf", "tests")
TEXT_SUFFIXES = {".py", ".md", ".rst", ".txt", ".toml", ".cfg", ".ini", ".yaml", ".yml"}

#: (what, pattern): each names the kind of note it finds.
PATTERNS = [
    ("tracker item", re.compile(r"\bissues?\s*#?\s*\d+", re.IGNORECASE)),
    ("tracker item", re.compile(r"\bthe issue's\b", re.IGNORECASE)),
    # a bare "#12": not a hex colour ("#000000", "#17becf": six hex digits), not "&#12;"
    ("tracker item", re.compile(r"(?<![\w&#])#\d{1,5}(?![\w;])")),
    ("tracker item", re.compile(r"\bitems?\s+\d+\b", re.IGNORECASE)),
    ("work note", re.compile(r"\bwork[\s_-]?notes?\b", re.IGNORECASE)),
    ("work note", re.compile(r"(?<![\w.])notes/|\.\./shared\b|\bshared/notes\b")),
    ("work note", re.compile(r"\bbrief's\b|\b(?:per|in|from) the brief\b", re.IGNORECASE)),
    ("work log", re.compile(
        r"\b(?:this|that|an?|the|earlier|previous|prior|last|next|later|another|other|one)"
        r"\s+(?:earlier\s+|previous\s+|later\s+)?sessions?\b(?![\s_-]*scop)"
        r"(?!\s+(?:fixture|start|finish))", re.IGNORECASE)),
    ("work log", re.compile(r"\bsessions?[\s_-](?:notes?|log|summary|report|handoff)\b",
                            re.IGNORECASE)),
    ("left-over", re.compile(r"\bTODO\b|\bFIXME\b|\bXXX\b")),
]


def notes_in(text: str) -> list[tuple[int, str, str]]:
    """(line, kind, matched text) for every work note or tracker reference in ``text``."""
    found = [(text.count("\n", 0, m.start()) + 1, kind, m.group(0))
             for kind, pattern in PATTERNS for m in pattern.finditer(text)]
    return sorted(found)


def _files() -> list[Path]:
    this = Path(__file__).resolve()
    return sorted(p for top in SCANNED for p in (ROOT / top).rglob("*")
                  if p.suffix in TEXT_SUFFIXES and p.is_file() and p.resolve() != this
                  and "__pycache__" not in p.parts)


@pytest.mark.parametrize("text", [
    "a fair comparison, issue 7 item 7",
    "the controller file format of Issue 16",
    "see issue #12",
    "fixed in #31",
    "# -- item 3: the classical controller's state-space form",
    "the numbers of the issue's example",
    "the work notes say", "see notes/fleet.md", "../shared/DESIGN.md", "shared/notes/x",
    "the brief's figure",
    "an earlier session left this", "as this session measured", "session notes",
    "TODO(someone): later", "FIXME",
])
def test_each_kind_of_note_is_found(text):
    assert notes_in(text), text


@pytest.mark.parametrize("text", [
    '_LOG_COLOURS = ("#000000", "#1f77b4", "#2ca02c", "#17becf", "#393b79")',
    '@pytest.fixture(scope="session")',
    "a session-scoped, xdist-safe fixture", "the session fixture",
    "subprocess.Popen(cmd, start_new_session=True)",
    "todo = [t for t in tasks if t]",
    "phase relative to the fitted model, no wrapping issue",
    "step 3 of :func:`lmi_hinf`", "rows 1 to 3", "x[1] # 12 Hz", "&#12;",
    "the notes of a chord", "a brief pause",
])
def test_the_code_s_own_words_are_not_notes(text):
    assert notes_in(text) == [], text


def test_no_work_notes_or_tracker_references_in_the_tree():
    files = _files()
    assert any(p.name == "loops.py" for p in files)       # the scan reaches the packages
    found = [f"{p.relative_to(ROOT)}:{line}: {kind}: {hit!r}"
             for p in files for line, kind, hit in notes_in(p.read_text(encoding="utf-8"))]
    assert found == []
