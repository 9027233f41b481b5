"""The start-value file of an exported FMU (resources/start_values.dat, docs/export.md): one table for
the Python writer (tailsitter_fmu/export) and the C reader (fmu_src/fmu_start.c), whose
start_format.h build.py generates from it (fmubuild/cheaders.py).

Layout (integers and floats little-endian)::

    magic "TSSTARTV" | u32 version | u32 number of entries
    | u8 length, base token (the binary's GUID / instantiation token)
    | u8 length, token (the exported modelDescription's GUID / instantiation token)
    | entries: u8 kind ('r' Real, 'i' Integer) | u32 value reference | u8 name length | name | f64 value
    | u32 CRC-32 (zlib's) of everything before

One entry per parameter of the variable table, in its order; an Integer's value is an integral f64.
"""

from __future__ import annotations

FILE = "start_values.dat"
RESOURCE = f"resources/{FILE}"
MAGIC = b"TSSTARTV"
VERSION = 1
MAX_BYTES = 1 << 20
MAX_TEXT = 255   # a token or a name: u8 length
