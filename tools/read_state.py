#!/usr/bin/python3
"""Print what a tiltdem state file (a packing or a checkpoint) holds.

Usage: read_state.py FILE

An example reader with h5py (Debian: python3-h5py): it lists the root attributes, then every
group and dataset with its shape, element type and attributes. It checks nothing; tiltdem
verifies the header, the size and the checksums whenever it reads a file, and docs/formats.md
("State files (HDF5)") shows how to verify a file in Python too.
"""
import sys

import h5py

# Root attributes of the file layer (shown on the first line) and the per-dataset checksum.
RESERVED = ("format", "format_version", "kind", "created_by", "complete")


def text(value):
    return value.decode() if isinstance(value, bytes) else value


def attributes(obj, skip=()):
    return "  ".join(f"{k} = {text(v)}" for k, v in obj.attrs.items() if k not in skip)


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        f = h5py.File(argv[1], "r")
    except OSError as e:
        print(f"{argv[1]}: cannot open: {e}", file=sys.stderr)
        return 1
    with f:
        a = f.attrs
        print(f"{argv[1]}: format: {text(a.get('format'))}  "
              f"format_version: {a.get('format_version')}  kind: {text(a.get('kind'))}  "
              f"created_by: {text(a.get('created_by'))}")
        print(f"/  {attributes(f, RESERVED)}".rstrip())

        def show(name, obj):
            if isinstance(obj, h5py.Group):
                print(f"/{name}/  {attributes(obj)}".rstrip())
            else:
                print(f"/{name}  {obj.shape} {obj.dtype}  {attributes(obj, ('crc32',))}".rstrip())

        f.visititems(show)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
