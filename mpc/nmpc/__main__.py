"""``python -m mpc.nmpc cache [--where | --clear] [--cache-dir DIR]``: the NMPC's compiled-code cache.

``--where`` (the default) prints the folder (:func:`mpc.nmpc.jit_cache.default_cache_dir`,
or ``--cache-dir``); ``--clear`` deletes its entries (:func:`mpc.nmpc.jit_cache.clear_cache`)
and says how many files went.
"""

from __future__ import annotations

import argparse
import sys

from .jit_cache import clear_cache, resolve_cache_dir


def main(argv: list[str] | None = None) -> int:
    """Run the command; return its exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    ap = argparse.ArgumentParser(prog="python -m mpc.nmpc", description="The NMPC's compiled-code cache.")
    sub = ap.add_subparsers(dest="command", required=True)
    cache = sub.add_parser("cache", help="where the compiled code lives; clear it")
    what = cache.add_mutually_exclusive_group()
    what.add_argument("--where", action="store_true", help="print the cache folder (the default)")
    what.add_argument("--clear", action="store_true", help="delete the cache's entries")
    cache.add_argument("--cache-dir", default=None, help="the folder (default: $PNEUMATIC_MPC_NMPC_CACHE, else "
                                                         "$XDG_CACHE_HOME/pneumatic-mpc/nmpc, else ~/.cache/...)")
    args = ap.parse_args(argv)
    folder = resolve_cache_dir(args.cache_dir)
    if args.clear:
        print(f"removed {clear_cache(folder)} files from {folder}")
    else:
        print(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
