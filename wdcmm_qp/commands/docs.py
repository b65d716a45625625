"""``wdcmm-qp docs``: where the documentation pages (installed with the package) and a built site are;
``--open`` opens the site in a browser (or, when none is built, the index page's Markdown)."""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path

SITE_INDEX = "index.html"


def pages_dir() -> Path:
    """The folder of the documentation pages: the installed ``wdcmm_qp.docs``, else the checkout's ``docs/``."""
    try:
        return Path(str(resources.files("wdcmm_qp.docs")))
    except ModuleNotFoundError:  # imported from a source checkout that was not installed
        return Path(__file__).resolve().parents[2] / "docs"


def site_dir(pages: Path | None = None) -> Path | None:
    """The built site (``make docs``: ``site/`` beside ``docs/`` in a checkout), or None if none is built."""
    site = (pages or pages_dir()).resolve().parent / "site"
    return site if (site / SITE_INDEX).is_file() else None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("docs", help="where the documentation pages and the built site are; --open opens it",
                       description="Print where the documentation pages (installed with the package) and the "
                                   "built site (make docs, in a checkout) are.")
    p.add_argument("--open", action="store_true",
                   help="open the built site in a browser (without one: the index page's Markdown)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import OutputError
    from ..formulation import formulations_dir

    pages = pages_dir()
    if not (pages / "index.md").is_file():
        raise OutputError(f"the documentation pages are not installed (no index.md in {str(pages)!r})")
    site = site_dir(pages)
    print(f"pages:       {pages} ({len(list(pages.glob('*.md')))} Markdown pages; start at index.md)")
    print(f"derivations: {formulations_dir()} (qp_derivation.md, acc_derivation.md)")
    print(f"site:        {site / SITE_INDEX}" if site else "site:        not built (in a checkout: make docs)")
    if args.open:
        import webbrowser

        target = (site / SITE_INDEX) if site else (pages / "index.md")
        if not webbrowser.open(target.resolve().as_uri()):
            print(f"no browser could be started; open {target}")
    return 0
