"""Split a CasADi-generated C file into translation units that compile in parallel.

CasADi writes one file: a preamble (macros, helpers, solver glue, constants) and one
``static int casadi_fN(const casadi_real** arg, ...)`` per function of the graph. The large ones
are the leaf SX functions (the kinematics, the QP data, the certificates: straight-line code that
calls no other ``casadi_fN``), and the compiler spends its time there. :func:`split_source` moves
the leaf functions into ``parts`` extra units of about equal size: in each, the preamble's
preprocessor lines and a ``static`` copy of every helper the moved code names; the moved functions
become hidden (not exported) non-static symbols, declared in the main unit in their place. The
symbols keep CasADi's per-file prefix, so two kernels loaded in one process never share a name.
A file that does not have the expected shape is returned whole (one unit).
"""

from __future__ import annotations

import re

_FUNC = re.compile(r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                   r"casadi_real\* w, int mem\) \{$")
_HELPER = re.compile(r"^(?:casadi_real|casadi_int|void|int) (casadi_[a-z_0-9]+)\(")
_CALL = re.compile(r"\bcasadi_f\d+\b")
_NAME = re.compile(r"\bcasadi_[a-z_0-9]+\b")
#: Leaf functions smaller than this many lines stay in the main unit.
MIN_LINES = 400
_HIDDEN = '__attribute__((visibility("hidden"))) '


def _blocks(lines: list[str], start: int) -> int:
    """Index one past the line closing the top-level block whose first ``{`` is on line ``start``
    or the next one."""
    depth, opened = 0, False
    for i in range(start, len(lines)):
        depth += lines[i].count("{") - lines[i].count("}")
        opened = opened or "{" in lines[i]
        if opened and depth == 0:
            return i + 1
        if not opened and i > start + 1:
            break
    raise ValueError("unbalanced braces")


def split_source(text: str, parts: int) -> list[str]:
    """The units of ``text`` (the main unit first; see module docstring)."""
    lines = text.split("\n")
    funcs: list[tuple[str, int, int]] = []
    i = 0
    while i < len(lines):
        m = _FUNC.match(lines[i])
        if m:
            end = _blocks(lines, i)
            funcs.append((m.group(1), i, end))
            i = end
        else:
            i += 1
    if parts < 1 or not funcs:
        return [text]
    first = funcs[0][1]
    pre = lines[:first]
    helpers: dict[str, list[str]] = {}
    macros: list[str] = []
    i = 0
    while i < len(pre):
        m = _HELPER.match(pre[i])
        if m:
            end = _blocks(pre, i)
            helpers[m.group(1)] = pre[i:end]
            i = end
            continue
        if pre[i].lstrip().startswith("#"):
            macros.append(pre[i])
        i += 1
    leaves = [(n, a, b) for n, a, b in funcs
              if b - a >= MIN_LINES and not any(c != n for c in _CALL.findall("\n".join(lines[a + 1:b])))]
    if not leaves:
        return [text]
    groups: list[list[tuple[str, int, int]]] = [[] for _ in range(min(parts, len(leaves)))]
    for leaf in sorted(leaves, key=lambda t: t[1] - t[2]):  # largest first, into the smallest group
        min(groups, key=lambda g: sum(b - a for _, a, b in g)).append(leaf)
    units = []
    for g in groups:
        body = "\n".join("\n".join([_HIDDEN + lines[a][len("static "):], *lines[a + 1:b]]) for _, a, b in g)
        used, todo = set(), set(_NAME.findall(body)) & set(helpers)
        while todo:  # the helpers the moved code names, and those they name
            used |= todo
            todo = {n for h in todo for n in _NAME.findall("\n".join(helpers[h]))} & set(helpers) - used
        own = [ln for name, h in helpers.items() if name in used for ln in ["static " + h[0], *h[1:]]]
        units.append("\n".join([*macros, *own, body, ""]))
    moved = {a: (n, b) for g in groups for n, a, b in g}
    out, i = [], 0
    while i < len(lines):
        if i in moved:
            out.append(_HIDDEN + lines[i][len("static "):-2] + ";")
            i = moved[i][1]
        else:
            out.append(lines[i])
            i += 1
    return ["\n".join(out), *units]
