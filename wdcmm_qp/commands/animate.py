"""``wdcmm-qp animate``: the replay of a saved run, as an interactive page (.html), a GIF or an MP4."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("animate", help="replay a saved run in 3-D: an offline HTML page, a GIF or an MP4")
    p.add_argument("run", metavar="RUN.npz", help="a run written by simulate or reproduce")
    p.add_argument("--out", default=None, metavar="FILE.html|.gif|.mp4",
                   help="output file; its suffix picks the kind (default: RUN.html beside the run)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="at most N shown instants (default: 200 for .html and .mp4, 100 for .gif)")
    p.add_argument("--robot", default=None,
                   help="the run's robot: shipped name or robot .toml; given, it replaces the one the run's .json "
                        "names (default: that one, else wmsdm)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar of a GIF's or MP4's frames (on stderr)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from ..infra.lock import OutputLock
    from ..infra.progress import ticked_bar
    from ..replay.source import check_output, load_run, robot_of_run
    from ..replay.writer import check_frames, write_replay

    t0 = time.perf_counter()
    out = Path(args.out) if args.out is not None else Path(args.run).with_suffix(".html")
    _, kind = check_output(out)  # every input checked before anything is created
    check_frames(args.frames, kind)
    res = load_run(args.run)
    rob = robot_of_run(res, args.robot or "wmsdm", override=args.robot is not None)
    with OutputLock(out.parent, command="wdcmm-qp animate"), \
            ticked_bar(None, desc="animate", unit="frame", enabled=kind != "html" and not args.no_progress):
        path = write_replay(res, out, robot=rob, max_frames=args.frames, name=Path(args.run).stem)
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB, {time.perf_counter() - t0:.1f} s)")
    return 0
