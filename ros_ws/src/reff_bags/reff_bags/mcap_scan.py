"""
McapScan: read one MCAP file chunk by chunk, going on past damaged chunks (ROS-free).

MCAP chunks stand alone: each holds its schema, channel and message records,
compressed or not, with a CRC of the uncompressed bytes. The file is walked
record by record from the start. A chunk that fails (CRC mismatch,
decompression error, record lengths that overrun it) is skipped whole and
noted in :attr:`McapScan.losses` with its message count, from the summary's
chunk index or the message index records written after it. Where the
framing itself is broken (an opcode or length that cannot be right), the
walk resumes at the next chunk: the next one the chunk index lists or, in a
file without a sound summary (a killed recording), the next offset that
holds a self-consistent chunk header. A chunk record's end is trusted only
when the chunk's own header (and the chunk index) agree with it: where one
length field is damaged, the chunk is read to the end at which it decodes and
passes its CRC, and the walk goes on from there (a loss of no messages, naming
the damaged field). A file that ends inside a record is an unfinished
recording: that loss is marked ``cut_off``.
"""

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from io import BytesIO
import mmap
import os
from pathlib import Path
import struct
from typing import NamedTuple
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, MessageIndex, Schema, Statistics

try:
    from lz4.frame import decompress as lz4_decompress, LZ4FrameDecompressor
except ImportError:  # pragma: no cover - lz4 is optional in mcap too
    lz4_decompress = LZ4FrameDecompressor = None
try:
    import zstandard
    ZstdError = zstandard.ZstdError
except ImportError:  # pragma: no cover
    zstandard = None
    ZstdError = McapError

MAGIC = b'\x89MCAP0\r\n'
_RECORD = struct.Struct('<BQ')
"""Every record starts with an opcode byte and a uint64 length."""
_CHUNK_HEAD = struct.Struct('<QQQII')
"""Chunk: start time, end time, uncompressed size, uncompressed CRC, compression length."""
_MESSAGE_HEAD = struct.Struct('<HIQQ')
"""Message: channel id, sequence, log time, publish time."""
_FOOTER = struct.Struct('<QQI')
_FOOTER_RECORD = _RECORD.size + _FOOTER.size
_OPCODES = frozenset(int(opcode) for opcode in Opcode)
_COMPRESSIONS = (b'', b'zstd', b'lz4')
_MIN_INFLATE_LIMIT = 64 * 2**20
"""A chunk's uncompressed size is not CRC-checked: refuse sizes beyond this (or 1024 x
the compressed size) rather than let a damaged header allocate gigabytes."""
DECODE_ERRORS = (McapError, ValueError, struct.error, zlib.error, EOFError, IndexError,
                 KeyError, OverflowError, MemoryError, RuntimeError, ZstdError)
"""What decoding damaged bytes raises (lz4 raises RuntimeError)."""


def plural(count: int, noun: str) -> str:
    """Return '1 chunk', '2 chunks'."""
    return f'{count} {noun}{"" if count == 1 else "s"}'


def summarise(losses: list['Loss']) -> str:
    """Say what the losses come to: 'lost 2 chunks (86 messages, and an unknown number more)'."""
    lost = [loss for loss in losses if loss.lost_data]
    if not lost:
        return 'lost nothing'
    chunks = plural(sum(loss.chunks or 0 for loss in lost), 'chunk')
    if any(loss.chunks is None for loss in lost):
        chunks += ' or more'
    messages = sum(loss.messages or 0 for loss in lost)
    if all(loss.messages is not None for loss in lost):
        counted = plural(messages, 'message')
    elif messages:
        counted = f'{plural(messages, "message")}, and an unknown number more'
    else:
        counted = 'messages unknown'
    return f'lost {chunks} ({counted})'


class _Exact(ReadDataStream):
    """A ReadDataStream over bytes that fails on a short read instead of returning less."""

    def __init__(self, data: bytes) -> None:
        super().__init__(BytesIO(data))

    def read(self, length: int) -> bytes:
        if length < 0:
            raise EndOfFile()
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


@dataclass
class Loss:
    """A damaged stretch of one file that the walk skipped."""

    path: Path
    offset: int
    """Byte offset of the first skipped record."""
    reason: str
    chunks: int | None = 1
    """Chunks lost; None when unknown (the framing was broken and there is no index)."""
    messages: int | None = None
    """Messages lost; None when no index says how many the lost chunks held."""
    cut_off: bool = False
    """The file ends inside this record: the chunk an unfinished recording was writing."""

    @property
    def lost_data(self) -> bool:
        """Whether anything but index records was lost."""
        return self.chunks != 0 or self.messages != 0

    def describe(self) -> str:
        """Say what was lost, where and why, in one clause."""
        if not self.lost_data:
            return f'damaged records at offset {self.offset} (no messages lost): {self.reason}'
        messages = ('messages unknown' if self.messages is None
                    else f'{self.messages} message{"" if self.messages == 1 else "s"}')
        if self.chunks == 0:
            return f'lost {messages} at offset {self.offset}: {self.reason}'
        chunks = ('an unknown number of chunks' if self.chunks is None
                  else f'{self.chunks} chunk{"" if self.chunks == 1 else "s"}')
        return f'lost {chunks} ({messages}) at offset {self.offset}: {self.reason}'


@dataclass(frozen=True)
class ScanMessage:
    """One message of an intact chunk (or of the data section), with its channel."""

    channel: Channel
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


class _RawMessage(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class McapScan:
    """One MCAP file: its schemas and channels, its intact messages, and what was lost."""

    def __init__(self, path: Path) -> None:
        """Name the file; nothing is read until :meth:`read_summary` or :meth:`records`."""
        self.path = Path(path)
        self._reset()

    def _reset(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.statistics: Statistics | None = None
        self.chunk_indexes: list[ChunkIndex] = []
        self.losses: list[Loss] = []
        self.has_footer = False
        self.has_summary = False
        self.summary_damage: str | None = None
        self.finished = False
        """The walk reached the end of the data section (DataEnd or Footer)."""
        self.walked = False
        """The walk went through the whole file (the caller did not stop early)."""
        self.intact_messages = 0
        """Messages of intact chunks on known channels, on every topic."""
        self._orphans: dict[int, int] = {}
        self._orphan_loss: Loss | None = None

    def read_summary(self) -> bool:
        """Read only the summary (schemas, channels, statistics, chunk index); True if sound."""
        self._reset()
        with self._mapped() as (buf, size):
            if size >= len(MAGIC):
                self._read_summary(buf, size)
        return self.has_summary

    def records_of_summary(self) -> Iterator[Schema | Channel]:
        """Yield the schemas and channels :meth:`read_summary` found."""
        yield from self.schemas.values()
        yield from self.channels.values()

    def records(self, with_messages: bool = True) -> Iterator[Schema | Channel | ScanMessage]:
        """Yield the schemas, channels and (``with_messages``) messages, in file order.

        Schemas and channels of a sound summary come first; each is yielded once.
        Damaged chunks are skipped and added to :attr:`losses` as they are met.
        """
        self._reset()
        with self._mapped() as (buf, size):
            if size < len(MAGIC):
                self.losses.append(Loss(self.path, 0, f'the file is truncated: {size} bytes, '
                                        'less than the MCAP magic', chunks=0, messages=0,
                                        cut_off=True))
            else:
                yield from self._walk(buf, size, with_messages)
        self._fill_from_statistics()
        self.walked = True

    # --- the file ---------------------------------------------------------------------

    @contextmanager
    def _mapped(self) -> Iterator[tuple[bytes | mmap.mmap, int]]:
        """Map the file (read in place, not copied); an empty file cannot be mapped."""
        with open(self.path, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            if not size:
                yield b'', 0
                return
            with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                yield buf, size

    def _read_summary(self, buf, size: int) -> int:
        """Read a sound summary; return where the data section ends (the size if unknown)."""
        footer = size - len(MAGIC) - _FOOTER_RECORD
        if footer < len(MAGIC) or buf[size - len(MAGIC):size] != MAGIC:
            return size
        opcode, length = _RECORD.unpack_from(buf, footer)
        if opcode != Opcode.FOOTER or length != _FOOTER.size:
            return size
        self.has_footer = True
        start, offsets_start, crc = _FOOTER.unpack_from(buf, footer + _RECORD.size)
        if start == 0:
            return footer
        if not len(MAGIC) < start <= footer:
            self.summary_damage = f'the footer puts the summary at byte {start}, outside the file'
            return footer
        # The CRC covers the summary and the footer up to the CRC itself.
        if crc and zlib.crc32(buf[start:footer + _RECORD.size + 16]) != crc:
            self.summary_damage = 'the summary section fails its CRC'
            return footer
        schemas, channels, indexes, statistics = {}, {}, [], None
        end = offsets_start if start < offsets_start <= footer else footer
        pos = start
        try:
            while pos < end:
                opcode, record_end = self._frame(buf, pos, end) or (None, None)
                if opcode is None:
                    raise McapError(f'bad record framing at byte {pos}')
                stream = _Exact(buf[pos + _RECORD.size:record_end])
                if opcode == Opcode.SCHEMA:
                    schema = Schema.read(stream)
                    schemas[schema.id] = schema
                elif opcode == Opcode.CHANNEL:
                    channel = Channel.read(stream)
                    channels[channel.id] = channel
                elif opcode == Opcode.CHUNK_INDEX:
                    indexes.append(ChunkIndex.read(stream))
                elif opcode == Opcode.STATISTICS:
                    statistics = Statistics.read(stream)
                pos = record_end
        except DECODE_ERRORS as error:
            self.summary_damage = f'the summary section is damaged ({_why(error)})'
            return footer
        self.schemas, self.channels = schemas, channels
        self.chunk_indexes = sorted(indexes, key=lambda index: index.chunk_start_offset)
        self.statistics = statistics
        self.has_summary = True
        return start

    @staticmethod
    def _frame(buf, pos: int, limit: int) -> tuple[int, int] | None:
        """Return (opcode, end) of the record at ``pos`` if it is framed plausibly."""
        if pos + _RECORD.size > limit:
            return None
        opcode, length = _RECORD.unpack_from(buf, pos)
        end = pos + _RECORD.size + length
        if opcode not in _OPCODES or end > limit:
            return None
        return opcode, end

    # --- the walk ---------------------------------------------------------------------

    def _walk(self, buf, size: int, with_messages: bool) -> Iterator:
        if buf[:len(MAGIC)] != MAGIC:
            self.losses.append(Loss(self.path, 0, 'the file does not start with the MCAP magic',
                                    chunks=0, messages=0))
        data_end = self._read_summary(buf, size)
        yield from self.schemas.values()
        yield from self.channels.values()
        index = {entry.chunk_start_offset: entry for entry in self.chunk_indexes}
        pending: Loss | None = None
        """A lost chunk whose message count the message index records after it give."""
        pos = len(MAGIC)
        while pos < data_end:
            frame = self._frame(buf, pos, data_end)
            entry = index.get(pos)
            ends = self._disputed_ends(buf, pos, frame, entry, data_end)
            if ends:
                # The record's length, the chunk header's and the index's disagree: the
                # chunk is read to whichever end it decodes at (its CRC decides).
                records = None
                for end in ends:
                    records = _chunk_at(buf, pos, end)
                    if records is not None:
                        self.losses.append(self._length_damage(buf, pos, end))
                        yield from self._accept(records, pos, with_messages)
                        pos, pending = end, None
                        break
                if records is not None:
                    continue
                if entry is None:
                    resume, pending = self._lose_disputed(buf, pos, size, data_end, ends)
                    if resume is None:
                        break
                    pos = resume
                    continue
            if entry is not None and (frame is None or frame[1] != pos + entry.chunk_length
                                      or buf[pos] != Opcode.CHUNK):
                # The index knows where this chunk ends even though its header is damaged.
                self.losses.append(Loss(self.path, pos, 'the chunk header is damaged',
                                        messages=self._indexed_count(buf, size, [entry])))
                pos, pending = pos + entry.chunk_length, None
                continue
            if frame is None:
                resume = self._resume_at(buf, pos, size, data_end)
                if resume is None:
                    self.losses.append(self._loss_to_end(buf, pos, size))
                    break
                self.losses.append(self._loss_between(buf, size, pos, resume))
                pos, pending = resume, None
                continue
            opcode, end = frame
            if opcode == Opcode.CHUNK:
                pending = None
                try:
                    records = _chunk_records(buf[pos + _RECORD.size:end])
                except DECODE_ERRORS as error:
                    loss = Loss(self.path, pos, _why(error), messages=self._indexed_count(
                        buf, size, [entry]) if entry is not None else None)
                    self.losses.append(loss)
                    pending = loss if loss.messages is None else None
                    if entry is None and self._frame(buf, end, data_end) is None:
                        # Its length may be the damaged part: look for the next chunk from here.
                        end = self._resume_at(buf, pos, size, data_end) or end
                else:
                    yield from self._accept(records, pos, with_messages)
            elif opcode == Opcode.MESSAGE_INDEX and pending is not None:
                try:
                    entries = MessageIndex.read(_Exact(buf[pos + _RECORD.size:end])).records
                    pending.messages = (pending.messages or 0) + len(entries)
                except DECODE_ERRORS:
                    pending = None
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                # Records outside chunks (an unchunked file); no CRC guards them.
                try:
                    records = [_parse_record(opcode, buf[pos + _RECORD.size:end])]
                except DECODE_ERRORS as error:
                    records = []
                    self.losses.append(Loss(self.path, pos, _why(error), chunks=0,
                                            messages=int(opcode == Opcode.MESSAGE)))
                yield from self._accept(records, pos, with_messages)
            elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
                self.finished = True
                break
            pos = end
        if data_end < size and pos >= data_end:
            self.finished = True

    def _disputed_ends(self, buf, pos: int, frame: tuple[int, int] | None,
                       entry: ChunkIndex | None, data_end: int) -> list[int]:
        """Return where a chunk at ``pos`` may end when its length fields disagree, else [].

        The record's end is trusted only when the chunk's own header (its records
        length) and the chunk index, if any, agree with it. A file cut off inside
        its last chunk has no end to try: []. A record that is not a chunk, where the
        index puts one or whose body is a self-consistent chunk, is a chunk whose
        opcode is damaged.
        """
        chunk = buf[pos] == Opcode.CHUNK
        if not chunk and entry is None:
            return [frame[1]] if frame is not None and _looks_like_chunk(buf, pos, data_end) \
                else []
        header = _header_end(buf, pos, data_end)
        record = frame[1] if frame is not None else None
        indexed = pos + entry.chunk_length if entry is not None else None
        if (chunk and record is not None and header in (None, record)
                and indexed in (None, record)):
            return []
        ends = []
        for end in (indexed, header, record):
            if end is not None and pos + _RECORD.size < end <= data_end and end not in ends:
                ends.append(end)
        return ends

    def _length_damage(self, buf, pos: int, end: int) -> Loss:
        """Say which field of the chunk at ``pos``, intact to ``end``, was damaged."""
        opcode, length = _RECORD.unpack_from(buf, pos)
        size = end - pos - _RECORD.size
        if opcode != Opcode.CHUNK:
            why = f'a chunk opcode is damaged (0x{opcode:02x}; read as a chunk, it is intact)'
        elif length != size:
            why = (f'a chunk record length is damaged ({length} bytes; read by its header, '
                   f'the chunk is {size} bytes and intact)')
        else:
            why = ('a chunk header records length is damaged (read by its record length of '
                   f'{size} bytes, the chunk is intact)')
        return Loss(self.path, pos, why, chunks=0, messages=0)

    def _lose_disputed(self, buf, pos: int, size: int, data_end: int,
                       ends: list[int]) -> tuple[int | None, Loss | None]:
        """Note the chunk at ``pos`` lost (it decodes at none of ``ends``); return where to go on.

        The walk goes on at the first of ``ends`` that a plausible record follows,
        else at the next self-consistent chunk header; the message index records
        after the lost chunk, when the walk meets them, count its messages.
        """
        opcode, length = _RECORD.unpack_from(buf, pos)
        loss = Loss(self.path, pos, f'the chunk record length ({length} bytes) and its '
                    'header disagree, and it decodes to neither end' if opcode == Opcode.CHUNK
                    else f'a chunk whose opcode is damaged (0x{opcode:02x}) is damaged too')
        self.losses.append(loss)
        resume = next((end for end in ends if self._follows(buf, end, data_end)), None)
        if resume is None:
            resume = self._resume_at(buf, pos, size, data_end)
            if resume is None:
                loss.chunks = None
                loss.reason += '; no intact chunk after it'
                return None, None
            loss.reason += f'; skipped to byte {resume}'
        return resume, loss

    def _follows(self, buf, pos: int, data_end: int) -> bool:
        """Whether a record plausibly starts at ``pos`` (or the data section ends there)."""
        if pos == data_end:
            return True
        frame = self._frame(buf, pos, data_end)
        return frame is not None and (frame[0] != Opcode.CHUNK
                                      or _chunk_header_ok(buf, pos, data_end))

    def _accept(self, records: list, offset: int, with_messages: bool) -> Iterator:
        orphans: dict[int, int] = {}
        for record in records:
            if isinstance(record, _RawMessage):
                channel = self.channels.get(record.channel_id)
                if channel is None:
                    orphans[record.channel_id] = orphans.get(record.channel_id, 0) + 1
                    continue
                self.intact_messages += 1
                if with_messages:
                    yield ScanMessage(channel, record.log_time, record.publish_time,
                                      record.sequence, record.data)
            elif isinstance(record, Schema):
                if record.id not in self.schemas:
                    self.schemas[record.id] = record
                    yield record
            elif record.id not in self.channels:
                self.channels[record.id] = record
                yield record
        if orphans:
            # One loss for all of them: every later chunk would repeat it otherwise.
            self._orphans.update(orphans)
            ids = ', '.join(str(i) for i in sorted(self._orphans))
            why = f'messages on channels {ids}, whose channel records were in a lost chunk'
            if self._orphan_loss is None:
                self._orphan_loss = Loss(self.path, offset, why, chunks=0, messages=0)
                self.losses.append(self._orphan_loss)
            self._orphan_loss.reason = why
            self._orphan_loss.messages += sum(orphans.values())

    def _resume_at(self, buf, pos: int, size: int, data_end: int) -> int | None:
        """Return where the next intact-looking chunk after ``pos`` starts, or None."""
        if self.chunk_indexes:
            later = [e.chunk_start_offset for e in self.chunk_indexes
                     if e.chunk_start_offset > pos]
            return later[0] if later else (data_end if data_end < size else None)
        found = buf.find(b'\x06', pos + 1)
        while found != -1:
            if _chunk_header_ok(buf, found, size):
                return found
            found = buf.find(b'\x06', found + 1)
        return data_end if data_end < size else None

    def _loss_between(self, buf, size: int, pos: int, resume: int) -> Loss:
        reason = (f'bad record framing (opcode 0x{buf[pos]:02x}); skipped to byte {resume}')
        if self.chunk_indexes:
            skipped = [e for e in self.chunk_indexes if pos <= e.chunk_start_offset < resume]
            return Loss(self.path, pos, reason, chunks=len(skipped),
                        messages=self._indexed_count(buf, size, skipped))
        if buf[pos] == Opcode.CHUNK:
            return Loss(self.path, pos, reason)
        return Loss(self.path, pos, reason, chunks=None)

    def _loss_to_end(self, buf, pos: int, size: int) -> Loss:
        if not self.has_footer and buf[pos] in _OPCODES:
            header_cut = pos + _RECORD.size + _CHUNK_HEAD.size > size
            if buf[pos] == Opcode.CHUNK and (header_cut or _chunk_header_ok(buf, pos, size)):
                return Loss(self.path, pos, f'the file is truncated inside it at byte {size} '
                            '(the unfinished last chunk of a recording cut off mid-write)',
                            cut_off=True)
            if buf[pos] != Opcode.CHUNK and (pos + _RECORD.size > size or _RECORD.unpack_from(
                    buf, pos)[1] < 2**32):
                return Loss(self.path, pos, f'the file is truncated inside an index record at '
                            f'byte {size} (a recording cut off mid-write)', chunks=0,
                            messages=0, cut_off=True)
        skipped = [e for e in self.chunk_indexes if e.chunk_start_offset >= pos]
        return Loss(self.path, pos, 'bad record framing and no intact chunk after it',
                    chunks=len(skipped) if self.chunk_indexes else None,
                    messages=self._indexed_count(buf, size, skipped) if self.chunk_indexes
                    else None)

    def _indexed_count(self, buf, size: int, entries: list[ChunkIndex]) -> int | None:
        """Return how many messages the chunks held, from their message index records."""
        total = 0
        for entry in entries:
            if entry.message_index_length == 0 and not entry.message_index_offsets:
                return None
            for offset in entry.message_index_offsets.values():
                frame = self._frame(buf, offset, size)
                if frame is None or frame[0] != Opcode.MESSAGE_INDEX:
                    return None
                try:
                    total += len(MessageIndex.read(
                        _Exact(buf[offset + _RECORD.size:frame[1]])).records)
                except DECODE_ERRORS:
                    return None
        return total

    def _fill_from_statistics(self) -> None:
        """Give the one loss of unknown size the count the statistics leave for it."""
        unknown = [loss for loss in self.losses if loss.messages is None]
        if self.statistics is None or len(unknown) != 1:
            return
        known = sum(loss.messages for loss in self.losses if loss.messages is not None)
        rest = self.statistics.message_count - self.intact_messages - known
        if rest >= 0:
            unknown[0].messages = rest


def _why(error: Exception) -> str:
    if isinstance(error, (EndOfFile, EOFError)):
        return 'a record inside it ends early'
    return str(error) or type(error).__name__


def _header_end(buf, pos: int, size: int) -> int | None:
    """Return where the chunk at ``pos`` ends by its header's records length, or None.

    None when the header is unreadable (cut off, a compression name no writer
    uses); the end may lie past ``size``. The record's own length is not looked at.
    """
    name_at = pos + _RECORD.size + _CHUNK_HEAD.size
    if name_at > size:
        return None
    name_length = _CHUNK_HEAD.unpack_from(buf, pos + _RECORD.size)[4]
    length_at = name_at + name_length
    if name_length > 4 or length_at + 8 > size:
        return None
    if bytes(buf[name_at:length_at]) not in _COMPRESSIONS:
        return None
    return length_at + 8 + struct.unpack_from('<Q', buf, length_at)[0]


def _chunk_header_ok(buf, pos: int, size: int) -> bool:
    """Whether ``pos`` holds a self-consistent chunk header (its length fields agree)."""
    return buf[pos] == Opcode.CHUNK and _looks_like_chunk(buf, pos, size)


def _looks_like_chunk(buf, pos: int, size: int) -> bool:
    """Whether the record at ``pos``, whatever its opcode, holds a self-consistent chunk."""
    end = _header_end(buf, pos, size)
    if end is None:
        return False
    head = pos + _RECORD.size
    _, length = _RECORD.unpack_from(buf, pos)
    start, stop, uncompressed, _, name_length = _CHUNK_HEAD.unpack_from(buf, head)
    records_length = end - (head + _CHUNK_HEAD.size + name_length + 8)
    # An 8-byte length equal to the record length less the header is no accident;
    # an empty chunk (all zeros would pass) holds nothing worth resuming at.
    return (start <= stop and records_length > 0 and end == head + length
            and (name_length or uncompressed == records_length))


def _chunk_at(buf, pos: int, end: int) -> list | None:
    """Decode the chunk at ``pos`` as ending at ``end``; None if it is damaged read so.

    Its records length is taken to be what fits (whatever the header says), and
    compressed data must end exactly there: decompressors ignore trailing bytes.
    """
    if _header_end(buf, pos, end) is None:
        return None
    head = pos + _RECORD.size
    length_at = head + _CHUNK_HEAD.size + _CHUNK_HEAD.unpack_from(buf, head)[4]
    body = bytearray(buf[head:end])
    struct.pack_into('<Q', body, length_at - head, end - length_at - 8)
    try:
        return _chunk_records(bytes(body), exact=True)
    except DECODE_ERRORS:
        return None


def _chunk_records(body: bytes, exact: bool = False) -> list:
    """Decode one chunk record's body into its records; DECODE_ERRORS if it is damaged.

    ``exact``: compressed data followed by other bytes is damage too.
    """
    stream = _Exact(body)
    chunk = Chunk.read(stream)
    if chunk.compression.encode() not in _COMPRESSIONS:
        raise McapError(f'unknown compression {chunk.compression!r}')
    if chunk.uncompressed_size > max(_MIN_INFLATE_LIMIT, 1024 * len(chunk.data)):
        raise McapError(f'implausible uncompressed size {chunk.uncompressed_size}')
    if chunk.compression == 'zstd':
        if zstandard is None:
            raise McapError('zstd compression, and zstandard is not installed')
        data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == 'lz4':
        if lz4_decompress is None:
            raise McapError('lz4 compression, and lz4 is not installed')
        data = lz4_decompress(chunk.data)
    else:
        data = chunk.data
    if len(data) != chunk.uncompressed_size:
        raise McapError(f'decompressed to {len(data)} bytes, not {chunk.uncompressed_size}')
    if exact and chunk.compression:
        # Decompressed within bounds already: this pass makes no more of it.
        stream = (zstandard.ZstdDecompressor().decompressobj() if chunk.compression == 'zstd'
                  else LZ4FrameDecompressor())
        stream.decompress(chunk.data)
        if not stream.eof or stream.unused_data:
            raise McapError('the compressed data ends before the chunk does')
    if chunk.uncompressed_crc:
        computed = zlib.crc32(data)
        if computed != chunk.uncompressed_crc:
            raise McapError(f'CRC mismatch (stored 0x{chunk.uncompressed_crc:08x}, '
                            f'computed 0x{computed:08x})')
    records = []
    pos = 0
    while pos < len(data):
        if pos + _RECORD.size > len(data):
            raise McapError(f'a record header inside the chunk overruns it at byte {pos}')
        opcode, length = _RECORD.unpack_from(data, pos)
        end = pos + _RECORD.size + length
        if end > len(data):
            raise McapError(f'a record inside the chunk overruns it at byte {pos}')
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            records.append(_parse_record(opcode, data[pos + _RECORD.size:end]))
        pos = end
    return records


def _parse_record(opcode: int, body: bytes) -> Schema | Channel | _RawMessage:
    if opcode == Opcode.MESSAGE:
        if len(body) < _MESSAGE_HEAD.size:
            raise McapError(f'a message record of {len(body)} bytes')
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body)
        return _RawMessage(channel_id, sequence, log_time, publish_time,
                           bytes(body[_MESSAGE_HEAD.size:]))
    if opcode == Opcode.SCHEMA:
        return Schema.read(_Exact(body))
    return Channel.read(_Exact(body))
