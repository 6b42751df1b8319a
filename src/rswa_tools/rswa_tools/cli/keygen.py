"""rswa keygen FILE: a new HMAC key for a signed run (rswa_ros.signing), readable by its owner only."""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("keygen", help="write a new key for signed runs (mode 0600; never overwrites)")
    p.add_argument("file")
    return p


def run(args) -> int:
    from rswa_ros.signing import KeyFileError, write_key

    try:
        path = write_key(args.file)
    except KeyFileError as e:
        print(f"rswa keygen: {e}", file=sys.stderr)
        return 2
    print(f"rswa keygen: wrote {path} (mode 0600). Give every node of a run the same file: "
          f"rswa train --key {path}, or -p key_file:={path} -p run_id:=RUN on each node")
    return 0
