"""CDR of whole arrays of flat messages at once: the library engine's run bags.

A message whose fields are primitives, fixed arrays of primitives, nested messages of
those, and strings whose text is the same in every message (the header's frame_id, an
empty fallback_reason) has one fixed byte layout. ``MessageLayout`` computes it from the type's definition (the
rosbags typestore of phev_core.bag_types, i.e. the installed .msg files) by the rules of
little-endian XCDR1, as ROS 2's rmw_fastrtps writes it: a 4-byte encapsulation header,
then each primitive aligned to its size counted from the end of that header, strings as
a uint32 length (with the NUL) and the bytes. ``encode`` fills a numpy structured array
with that layout from one array per field, so n messages cost a few numpy copies instead
of n Python serializations.

The padding bytes are zero. rmw_fastrtps leaves them as whatever was in its buffer, so a
recorded message and an encoded one with the same field values can differ in padding
bytes only; every CDR reader skips them (the equivalence test compares fields, decoded
by rclpy and by rosbags).
"""

import numpy as np

from phev_core.errors import InputError

ENCAPSULATION_CDR_LE = b'\x00\x01\x00\x00'
_PRIMITIVES = {
    'bool': '<u1', 'byte': '<u1', 'char': '<u1', 'uint8': '<u1', 'int8': '<i1', 'uint16': '<u2', 'int16': '<i2',
    'uint32': '<u4', 'int32': '<i4', 'uint64': '<u8', 'int64': '<i8', 'float32': '<f4', 'float64': '<f8',
}


class MessageLayout:
    """The fixed CDR layout of ``msgtype`` (e.g. 'phev_msgs/msg/PlantState') with the given
    text of every string field (dotted path -> str, e.g. {'header.frame_id': 'base_link'}),
    or with the texts of the serialized message ``example`` (``of_message``)."""

    def __init__(self, msgtype, strings, store=None, example=None):
        from phev_core.bag_types import typestore

        self.msgtype = msgtype
        self.store = store or typestore()
        self.strings = dict(strings)
        self.fields = []            # (dotted name, numpy dtype, offset from the start of the message)
        self.constants = []         # (offset, bytes) of the string fields: the same in every message
        self._end = 0               # offset after the encapsulation header
        placed = self._place(msgtype, '', example)
        unused = set(self.strings) - placed
        if unused:
            raise ValueError(f"{msgtype} has no string field {sorted(unused)}")
        self.size = 4 + self._end
        names = [name for name, _, _ in self.fields]
        self.dtype = np.dtype({'names': names, 'formats': [dtype for _, dtype, _ in self.fields],
                               'offsets': [offset for _, _, offset in self.fields], 'itemsize': self.size})
        self.template = np.zeros(self.size, np.uint8)
        self.template[:4] = np.frombuffer(ENCAPSULATION_CDR_LE, np.uint8)
        for offset, data in self.constants:
            self.template[offset:offset + len(data)] = np.frombuffer(data, np.uint8)
        # the byte ranges [begin, end) no field covers: the encapsulation header, the strings
        # and the padding, the same in every message (those of ``template``)
        covered = np.zeros(self.size, bool)
        for _, dtype, offset in self.fields:
            covered[offset:offset + dtype.itemsize] = True
        edges = np.flatnonzero(np.diff(np.concatenate(([True], covered, [True])).astype(np.int8)))
        self.constant_ranges = list(zip(edges[::2].tolist(), edges[1::2].tolist()))

    @classmethod
    def of_message(cls, msgtype, raw, store=None):
        """The layout of one serialized message of ``msgtype``, its strings' texts read from
        it (to decode a whole array of messages that have this layout)."""
        return cls(msgtype, {}, store, example=bytes(raw))

    def decode(self, rows):
        """Messages of this layout (uint8 array (n, size)) as a numpy structured array."""
        rows = np.ascontiguousarray(rows)
        if rows.ndim != 2 or rows.shape[1] != self.size:
            raise ValueError(f"{self.msgtype}: rows of {rows.shape[-1]} bytes, the layout has {self.size}")
        return rows.view(self.dtype).reshape(len(rows))

    def _align(self, size):
        self._end = (self._end + size - 1) // size * size

    def _place(self, msgtype, prefix, example):
        """Lay out the fields of ``msgtype`` from the current end; returns the dotted names
        of the string fields placed."""
        placed = set()
        _, fields = self.store.fielddefs[msgtype]
        for name, (kind, detail) in fields:
            dotted = prefix + name
            if kind.name == 'NAME':
                placed |= self._place(detail, dotted + '.', example)
                continue
            if kind.name == 'ARRAY' and detail[0][0].name == 'BASE' and detail[0][1][0] != 'string':
                (_, (base, _)), count = detail        # a fixed array of primitives: count in a row, no length
                dtype = np.dtype((_PRIMITIVES[base], (count,)))
                self._align(dtype.base.itemsize)
                self.fields.append((dotted, dtype, 4 + self._end))
                self._end += dtype.itemsize
                continue
            if kind.name != 'BASE':
                raise ValueError(f"{msgtype}.{name}: sequences and arrays of strings or messages have no fixed layout")
            base = detail[0]
            if base == 'string':
                self._align(4)
                if dotted not in self.strings and example is not None:
                    length = int.from_bytes(example[4 + self._end:8 + self._end], 'little')
                    self.strings[dotted] = example[8 + self._end:7 + self._end + length].decode()
                if dotted not in self.strings:
                    raise ValueError(f"{self.msgtype}: give the fixed text of its string field {dotted}")
                text = self.strings[dotted].encode() + b'\x00'
                self.constants.append((4 + self._end, len(text).to_bytes(4, 'little') + text))
                placed.add(dotted)
                self._end += 4 + len(text)
                continue
            dtype = np.dtype(_PRIMITIVES[base])
            self._align(dtype.itemsize)
            self.fields.append((dotted, dtype, 4 + self._end))
            self._end += dtype.itemsize
        return placed

    def encode(self, n, **values):
        """``n`` messages as a uint8 array (n, size): every field of ``fields`` given as an
        array of n values or one scalar (dots in nested names as double underscores:
        header__stamp__sec)."""
        return self.rows(n, **values).fill(np.empty((n, self.size), np.uint8), 0, n)

    def rows(self, n, **values):
        """``n`` messages given as ``encode`` takes them, encoded only when a writer asks for
        a block of them (``EncodedRows.fill``): a bag writer then lays each block straight
        into its chunk buffer, with no array of all n messages in between."""
        given = {name.replace('__', '.'): value for name, value in values.items()}
        missing = [name for name, _, _ in self.fields if name not in given]
        extra = set(given) - {name for name, _, _ in self.fields}
        if missing or extra:
            raise InputError(self.msgtype, 'fields', sorted(missing or extra),
                             'missing' if missing else 'not fields of the message')
        return EncodedRows(self, n, given)


class EncodedRows:
    """``n`` messages of one layout, their fields as arrays (or scalars), encoded block by
    block; a slice [begin:end] is the same messages from ``begin`` on (nothing copied)."""

    def __init__(self, layout, n, values, start=0):
        self.layout, self.n, self.values, self.start = layout, n, values, start
        self.size = layout.size

    def __len__(self):
        return self.n

    def __getitem__(self, part):
        begin, end, step = part.indices(self.n)
        if step != 1:
            raise ValueError('EncodedRows: slices of consecutive messages only')
        return EncodedRows(self.layout, max(0, end - begin), self.values, self.start + begin)

    def fill(self, out, begin, end):
        """Messages [begin, end) into ``out``: a uint8 array (end - begin, size) whose rows may
        be strided (a column of a writer's record buffer); returns ``out``."""
        template = self.layout.template
        first_row = self.start + begin
        for first, last in self.layout.constant_ranges:
            out[:, first:last] = template[first:last]
        for name, dtype, offset in self.layout.fields:
            value = self.values[name]
            if np.ndim(value) > (1 if dtype.shape else 0):
                value = value[first_row:first_row + end - begin]
            target = out[:, offset:offset + dtype.itemsize].view(dtype.base)
            target[...] = np.reshape(value, (-1, 1)) if not dtype.shape and np.ndim(value) else value
        return out
