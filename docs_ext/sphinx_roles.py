"""A griffe extension for the site's API reference (mkdocs.yml): the docstrings' Sphinx roles,
``:class:`~wdcmm_qp.errors.ConfigError``` or ``:func:`simulate```, shown as code (``ConfigError``,
``simulate``) instead of as raw role text. With ``~``, only the last part of the name is shown."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj|const):`(~?)([^`]+)`")


def plain(text: str) -> str:
    """``text`` with every Sphinx role replaced by a code span of its (shortened) target."""
    return ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)


class SphinxRoles(griffe.Extension):
    """Rewrite each object's docstring once it is loaded (before it is parsed)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain(obj.docstring.value)
