"""One status enumeration: every status the code produces is a member, with its words, and
the members behave as the plain strings of the JSON files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import loadcap
from loadcap.result import STATUS_TEXT
from loadcap.status import Status, status_text

PACKAGE = Path(loadcap.__file__).parent

#: a status set or returned as a literal: ``status = "x"``, ``status, message = "x"``,
#: ``status="x"``, ``"status": "x"``, ``return "x", (...)`` (honest_status),
#: ``ILPOutcome("x", ...)``, ``preset=("x", ...)`` (sweep points decided before solving)
_LITERAL = re.compile(
    r"""status\s*(?:,\s*message\s*)?=\s*"(\w+)"   # assignment, keyword
      | "status":\s*"(\w+)"                         # a row's dict
      | return\s+"(\w+)",                           # a (status, message) pair
      | ILPOutcome\(\s*"(\w+)"
      | preset=\("(\w+)"
    """,
    re.VERBOSE,
)

#: sources with another vocabulary: the duration sweep's knee (found, below_range, ...), the
#: static payload's per-pose verdicts (held, unbounded, cannot_hold_itself, ...), the
#: actuator sizing's search (max_solves: its own budget of solves)
_OTHER_VOCABULARY = {"sweeps/duration.py", "static.py", "sizing/uniform.py"}


def _produced() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel in _OTHER_VOCABULARY or rel == "status.py":
            continue
        for match in _LITERAL.finditer(path.read_text(encoding="utf-8")):
            name = next(g for g in match.groups() if g)
            found.setdefault(name, []).append(rel)
    return found


def _named() -> set[str]:
    """Statuses the code names as members (``Status.MAX_ITERATIONS``), by value."""
    found = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name != "status.py":
            for name in re.findall(r"\bStatus\.([A-Z_]+)\b", path.read_text(encoding="utf-8")):
                found.add(Status[name].value)
    return found


def test_every_status_the_code_produces_is_a_member():
    produced = _produced()
    # the scan finds the loop's, the solve's and the sweeps' statuses (so it can fail)
    seen = set(produced) | _named()
    assert {"converged", "max_iterations", "infeasible", "unverified", "error"} <= seen
    assert {"stalled", "lp_failure", "unreachable"} <= set(produced)  # as literals
    values = {s.value for s in Status}
    unknown = {name: where for name, where in produced.items() if name not in values}
    assert not unknown, f"statuses without a Status member: {unknown}"


def test_values_are_the_names_of_the_json_files():
    assert [s.value for s in Status] == [
        "converged",
        "unverified",
        "max_iterations",
        "time_limit",
        "stalled",
        "lp_failure",
        "numerical_failure",
        "interrupted",
        "infeasible",
        "unreachable",
        "error",
    ]
    for s in Status:
        assert s.name == s.value.upper()


def test_a_member_is_its_string():
    s = Status.CONVERGED
    assert s == "converged" and "converged" == s and isinstance(s, str)
    assert Status("stalled") is Status.STALLED
    assert {"converged": 1}[s] == 1  # same hash as the string
    assert json.dumps({"status": s}) == '{"status": "converged"}'
    assert json.loads(json.dumps(s)) == "converged"
    assert f"{s}" == "converged" and str(s) == "converged" and f"{s:>10}" == " converged"
    with pytest.raises(ValueError):
        Status("convergent")


def test_every_member_has_distinct_words():
    texts = [s.text for s in Status]
    assert all(t and t == t.strip() for t in texts)
    assert len(set(texts)) == len(texts)


def test_words_users_and_code_rely_on():
    # the stall advice
    assert "--solver highs" in Status.STALLED.text and "initial=" in Status.STALLED.text
    # the CLI replaces these words by "interrupted by SIGTERM"
    assert Status.INTERRUPTED.text.startswith("interrupted by the user")
    # an infeasible message: the words, then the blocking limit
    assert "even zero payload" in Status.INFEASIBLE.text
    for s in (Status.MAX_ITERATIONS, Status.TIME_LIMIT, Status.STALLED, Status.LP_FAILURE):
        assert "best iterate found, not a converged answer" in s.text


def test_sweep_only_and_success():
    assert [s for s in Status if s.sweep_only] == [Status.UNREACHABLE, Status.ERROR]
    assert Status.ERROR not in Status.of_solve() and Status.INFEASIBLE in Status.of_solve()
    assert [s for s in Status if s.success] == [Status.CONVERGED]


def test_status_text():
    assert status_text("time_limit") == Status.TIME_LIMIT.text
    assert status_text(Status.LP_FAILURE) == Status.LP_FAILURE.text
    assert status_text("from_a_newer_version") == "from_a_newer_version"


def test_status_text_table_is_a_view_of_the_enumeration():
    assert STATUS_TEXT == {s.value: s.text for s in Status if not s.sweep_only}
