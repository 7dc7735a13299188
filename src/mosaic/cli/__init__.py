"""The ``mosaic`` command line: a thin layer over the library, one module per command group.

Each module exports ``add_parser(subparsers)``; the groups are listed in
``mosaic.registry.COMMANDS`` and the parser is built explicitly from them (no registration by import
side effect). """

from __future__ import annotations

import argparse
import json
import sys

from mosaic import __version__


def emit(obj, as_json: bool, text: str | None = None) -> None:
    """With ``--json`` print exactly one JSON document on stdout, else the human text."""
    if as_json:
        json.dump(obj, sys.stdout, indent=2, default=str)
        sys.stdout.write("\n")
    else:
        print(text if text is not None else json.dumps(obj, indent=2, default=str))


def build_parser() -> argparse.ArgumentParser:
    from mosaic.registry import COMMANDS

    p = argparse.ArgumentParser(prog="mosaic", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"mosaic {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS.names():
        COMMANDS.get(name)(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from mosaic.data.download import DownloadError
    from mosaic.engines import WorkerLostError, auto_workers
    from mosaic.paths import DataMissingError

    try:
        with auto_workers():  # a command may run units in worker processes: mosaic's entry point is guarded
            return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return 0
    except DataMissingError as e:
        _say(f"mosaic: {e}")
        return 2
    except (DownloadError, ValueError, KeyError, FileNotFoundError, WorkerLostError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        _say(f"mosaic: error: {msg}")
        return 2
    except OSError as e:  # a path that is a folder, under a file, unwritable: the message names it
        where = f"{e.filename}: " if e.filename else ""
        _say(f"mosaic: error: {where}{e.strerror or e}")
        return 2


def _say(line: str) -> None:
    """``line`` on stderr, on a line of its own: a progress bar the error stopped is closed first
    (it would otherwise end the line the error begins)."""
    try:
        from tqdm import tqdm

        for bar in list(getattr(tqdm, "_instances", ())):
            bar.close()
    except Exception:  # noqa: BLE001 (the error matters, not the bar)
        pass
    print(line, file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
