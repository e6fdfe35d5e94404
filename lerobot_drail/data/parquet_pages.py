"""Bounding what reading a parquet file may allocate, before arrow decodes any of it.

Arrow trusts a file's own declarations when it reads: the footer says where each column chunk
lies and how many values it holds, and each page header says how many bytes its page
decompresses to and how many values it encodes. A few hostile bytes there make a small file
allocate gigabytes. `check_file_pages` reads those declarations itself (the footer through
pyarrow's metadata, the page headers with the small Thrift compact-protocol reader below), for
every column of the file, whether this package reads it or LeRobot does, and refuses a file
whose chunks lie outside it, whose pages overrun their chunk, declare other value counts than
the footer or decompress to more than their values can take, or whose values would decode to
more than `DECODED_RATIO` times its bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

# Thrift compact-protocol type ids.
T_TRUE, T_FALSE, T_BYTE, T_I16, T_I32, T_I64, T_DOUBLE, T_BINARY, T_LIST, T_SET, T_MAP, T_STRUCT = range(
    1, 13
)
MAX_DEPTH = 16
MAX_PAGE_HEADER = 1 << 20
# Page types (parquet.thrift PageType) and the PageHeader fields read here.
DATA_PAGE, DICTIONARY_PAGE, DATA_PAGE_V2 = 0, 2, 3
PAGE_TYPE, UNCOMPRESSED_SIZE, COMPRESSED_SIZE = 1, 2, 3
DATA_PAGE_HEADER, DICTIONARY_PAGE_HEADER, DATA_PAGE_HEADER_V2 = 5, 7, 8
# Bytes of one decoded value of each physical type (BYTE_ARRAY is bounded by its chunk's bytes).
VALUE_BYTES = {"BOOLEAN": 1, "INT32": 4, "INT64": 8, "INT96": 12, "FLOAT": 4, "DOUBLE": 8}
# A page may decompress to at most this many times its compressed bytes, plus twice its values as
# plain data: generous for every codec on real data, far below a decompression bomb.
COMPRESSION_RATIO = 64
SLACK_BYTES = 64 << 10
# A file's values may decode to at most this many times its bytes (or MIN_DECODED_BYTES): real
# datasets of float vectors or PNG frames decode to a few times theirs.
DECODED_RATIO = 64
MIN_DECODED_BYTES = 64 << 20


class PageBoundsError(ValueError):
    """A column's chunks or pages declare more than the file's bytes can hold."""


class ThriftError(ValueError):
    """Bytes that are not a Thrift compact-protocol struct."""


# A parsed struct: field id -> (type id, value); a list or set is (element type, [values]), a map
# (key type, value type, [(key, value)]), a binary `bytes`, a bool `bool`.
Struct = dict[int, tuple[int, Any]]


class CompactReader:
    """Reads Thrift compact-protocol values from `data[pos:end]`, never past `end`."""

    def __init__(self, data: bytes, pos: int = 0, end: int | None = None):
        self.data, self.pos, self.end = data, pos, len(data) if end is None else min(end, len(data))

    def byte(self) -> int:
        if self.pos >= self.end:
            raise ThriftError("truncated")
        self.pos += 1
        return self.data[self.pos - 1]

    def varint(self) -> int:
        value = shift = 0
        while True:
            b = self.byte()
            value |= (b & 0x7F) << shift
            if not b & 0x80:
                return value
            shift += 7
            if shift > 63:
                raise ThriftError("varint too long")

    def zigzag(self) -> int:
        n = self.varint()
        return (n >> 1) ^ -(n & 1)

    def value(self, ttype: int, depth: int) -> Any:
        if ttype in (T_TRUE, T_FALSE):  # a list element: one byte
            return self.byte() == 1
        if ttype == T_BYTE:
            return self.byte()
        if ttype in (T_I16, T_I32, T_I64):
            return self.zigzag()
        if ttype == T_DOUBLE:
            return self.bytes(8)
        if ttype == T_BINARY:
            return self.bytes(self.varint())
        if ttype in (T_LIST, T_SET):
            header = self.byte()
            size, elem = header >> 4, header & 0x0F
            if size == 15:
                size = self.varint()
            self.check_count(size)
            return elem, [self.value(elem, depth + 1) for _ in range(size)]
        if ttype == T_MAP:
            size = self.varint()
            if size == 0:
                return 0, 0, []
            self.check_count(size)
            types = self.byte()
            key, val = types >> 4, types & 0x0F
            return key, val, [(self.value(key, depth + 1), self.value(val, depth + 1)) for _ in range(size)]
        if ttype == T_STRUCT:
            return self.struct(depth + 1)
        raise ThriftError(f"unknown type {ttype}")

    def bytes(self, n: int) -> bytes:
        if n > self.end - self.pos:
            raise ThriftError("truncated")
        self.pos += n
        return self.data[self.pos - n : self.pos]

    def check_count(self, n: int) -> None:
        if n > self.end - self.pos:  # every element takes at least one byte
            raise ThriftError(f"a container of {n} elements in {self.end - self.pos} bytes")

    def struct(self, depth: int = 0) -> Struct:
        if depth > MAX_DEPTH:
            raise ThriftError("nested too deep")
        fields: Struct = {}
        last = 0
        while True:
            header = self.byte()
            ttype = header & 0x0F
            if ttype == 0:
                return fields
            delta = header >> 4
            fid = last + delta if delta else self.zigzag()
            last = fid
            value = ttype == T_TRUE if ttype in (T_TRUE, T_FALSE) else self.value(ttype, depth)
            fields[fid] = (ttype, value)


@dataclass
class PageHeader:
    """What a page header declares, and where its page lies (`start` is the header's offset)."""

    start: int
    header_bytes: int
    page_type: int
    uncompressed_size: int
    compressed_size: int
    num_values: int  # data and dictionary pages; 0 for others
    fields: Struct


def read_page_header(data: bytes, pos: int, end: int) -> PageHeader:
    """The page header at `data[pos:]` (it must end before `end`)."""
    reader = CompactReader(data, pos, min(end, pos + MAX_PAGE_HEADER))
    fields = reader.struct()

    def integer(struct: Struct, fid: int, what: str) -> int:
        ttype, value = struct.get(fid, (None, None))
        if ttype not in (T_I16, T_I32, T_I64):
            raise ThriftError(f"no {what}")
        return value

    page_type = integer(fields, PAGE_TYPE, "page type")
    num_values = 0
    for fid in (DATA_PAGE_HEADER, DICTIONARY_PAGE_HEADER, DATA_PAGE_HEADER_V2):
        if fid in fields:
            ttype, sub = fields[fid]
            if ttype != T_STRUCT:
                raise ThriftError("a page's sub-header is not a struct")
            num_values = integer(sub, 1, "value count")
    return PageHeader(
        start=pos,
        header_bytes=reader.pos - pos,
        page_type=page_type,
        uncompressed_size=integer(fields, UNCOMPRESSED_SIZE, "uncompressed size"),
        compressed_size=integer(fields, COMPRESSED_SIZE, "compressed size"),
        num_values=num_values,
        fields=fields,
    )


def leaf_count(arrow_type: pa.DataType) -> int:
    """How many parquet leaf columns an arrow field of `arrow_type` is stored as."""
    if pa.types.is_struct(arrow_type):
        return sum(leaf_count(arrow_type.field(i).type) for i in range(arrow_type.num_fields))
    if pa.types.is_map(arrow_type):
        return leaf_count(arrow_type.key_type) + leaf_count(arrow_type.item_type)
    if (
        pa.types.is_list(arrow_type)
        or pa.types.is_large_list(arrow_type)
        or pa.types.is_fixed_size_list(arrow_type)
    ):
        return leaf_count(arrow_type.value_type)
    return 1


def column_leaves(parquet: pq.ParquetFile) -> dict[str, range]:
    """The parquet leaf columns of each top-level arrow column."""
    leaves, start = {}, 0
    for field in parquet.schema_arrow:
        count = leaf_count(field.type)
        leaves[field.name] = range(start, start + count)
        start += count
    if start != parquet.metadata.num_columns:
        raise PageBoundsError(
            f"its schema has {start} leaf columns but its footer {parquet.metadata.num_columns}"
        )
    return leaves


def values_per_row(arrow_type: pa.DataType) -> int | None:
    """How many values each leaf of a column of `arrow_type` holds per row, where the type says
    (a scalar or a struct of scalars 1, a fixed-size list of them its size); None for
    variable-size lists."""
    if pa.types.is_struct(arrow_type):
        counts = {values_per_row(arrow_type.field(i).type) for i in range(arrow_type.num_fields)}
        return counts.pop() if len(counts) == 1 else None
    if pa.types.is_fixed_size_list(arrow_type):
        inner = values_per_row(arrow_type.value_type)
        return None if inner is None else arrow_type.list_size * inner
    if pa.types.is_list(arrow_type) or pa.types.is_large_list(arrow_type) or pa.types.is_map(arrow_type):
        return None
    return 1


def check_file_pages(path: str, parquet: pq.ParquetFile, per_row: dict[str, int] | None = None) -> None:
    """Refuse (`PageBoundsError`, naming the column) the parquet file `path` (opened as
    `parquet`) if any of its columns' chunks or pages declare more than the file holds: every
    chunk must lie inside the file and hold as many values per row as its type says (or as
    `per_row` says for a column: a list of the declared size); its pages, walked header by
    header as arrow reads them, must stay inside the chunk, declare the chunk's value count in
    all, and decompress to no more than `COMPRESSION_RATIO` times their bytes plus twice their
    values' plain size; and all the file's values must decode to at most `DECODED_RATIO` times
    its bytes (or `MIN_DECODED_BYTES`)."""
    metadata, per_row = parquet.metadata, per_row or {}
    with open(path, "rb") as f:
        size = f.seek(0, 2)
        f.seek(max(size - 8, 0))
        tail = f.read(8)
        # The footer, its length and the magic end the file; the chunks lie before them.
        footer_start = size - 8 - int.from_bytes(tail[:4], "little") if len(tail) == 8 else 0
        decoded = 0
        for name, leaves in column_leaves(parquet).items():
            expected = per_row.get(name, values_per_row(parquet.schema_arrow.field(name).type))
            for leaf in leaves:
                for group in range(metadata.num_row_groups):
                    chunk = metadata.row_group(group).column(leaf)
                    rows = metadata.row_group(group).num_rows
                    where = f"column {name} (row group {group})"
                    if expected is not None and chunk.num_values != rows * expected:
                        raise PageBoundsError(
                            f"{where} holds {chunk.num_values} values for its {rows} rows, not {expected} per row"
                        )
                    _check_chunk_pages(f, footer_start, chunk, where)
                    decoded += max(chunk.num_values, 0) * max(VALUE_BYTES.get(chunk.physical_type, 4), 4)
        if decoded > max(MIN_DECODED_BYTES, DECODED_RATIO * size):
            raise PageBoundsError(
                f"its values would decode to {decoded} bytes, more than its {size} bytes can hold"
            )


def _check_chunk_pages(f: Any, footer_start: int, chunk: Any, where: str) -> None:
    start = chunk.data_page_offset
    if chunk.has_dictionary_page and 0 < (chunk.dictionary_page_offset or 0) < start:
        start = chunk.dictionary_page_offset
    end = start + chunk.total_compressed_size
    if start < 4 or chunk.total_compressed_size < 0 or end > footer_start:
        raise PageBoundsError(
            f"{where} declares bytes {start}..{end}, outside the file's {footer_start} bytes of pages"
        )
    value_bytes = VALUE_BYTES.get(chunk.physical_type, 0)
    budget = (
        2 * max(chunk.num_values, 0) * max(value_bytes, 4) + COMPRESSION_RATIO * (end - start) + SLACK_BYTES
    )
    pos, seen, decompressed = start, 0, 0
    while pos < end and seen < chunk.num_values:
        try:
            page = _page_header_at(f, pos, end)
        except ThriftError as e:
            raise PageBoundsError(f"{where} has a malformed page header at byte {pos} ({e})") from None
        if min(page.uncompressed_size, page.compressed_size, page.num_values) < 0:
            raise PageBoundsError(f"{where} has a page at byte {pos} declaring a negative size or count")
        pos += page.header_bytes + page.compressed_size
        if pos > end:
            raise PageBoundsError(
                f"{where} has a page at byte {page.start} of {page.compressed_size} bytes, past its chunk's "
                f"end at byte {end}"
            )
        decompressed += page.uncompressed_size
        if decompressed > budget:
            raise PageBoundsError(
                f"{where} has pages declaring {decompressed} bytes once decompressed, more than its "
                f"{chunk.num_values} values in {end - start} bytes can take"
            )
        if page.page_type in (DATA_PAGE, DATA_PAGE_V2):
            seen += page.num_values
        elif page.page_type == DICTIONARY_PAGE and page.num_values > chunk.num_values:
            raise PageBoundsError(
                f"{where} has a dictionary of {page.num_values} values for {chunk.num_values} values"
            )
    if seen != chunk.num_values:
        raise PageBoundsError(f"{where} has pages holding {seen} values but declares {chunk.num_values}")


def _page_header_at(f: Any, pos: int, end: int) -> PageHeader:
    """The page header at byte `pos` of the open file `f`, read in a small window first."""
    for window in (8 << 10, MAX_PAGE_HEADER):
        f.seek(pos)
        data = f.read(min(window, end - pos))
        try:
            page = read_page_header(data, 0, len(data))
        except ThriftError as e:
            if str(e) == "truncated" and len(data) == window:
                continue
            raise
        page.start = pos
        return page
    raise ThriftError(f"longer than {MAX_PAGE_HEADER} bytes")
