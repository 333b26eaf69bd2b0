"""MAVLink FTP answered as a vehicle without files: every request gets its reply at once.

A ground station fetches parameters (MAVProxy: ``@PARAM/param.pck``) and component
metadata (QGroundControl) over MAVLink FTP when it can; unanswered, it waits out its own
timeouts (MAVProxy: twice 6 s) before the plain parameter protocol. Here sessions are
ended or reset as asked (ACK), reads and writes of a session get InvalidSession (none is
ever open), opening, listing or checking a path gets FileNotFound, anything else
UnknownCommand: each a NAK with the error code, as the MAVLink FTP specification gives.
"""

from __future__ import annotations

import struct

HEADER = struct.Struct("<HBBBBBBI")
"""seq_number, session, opcode, size, req_opcode, burst_complete, padding, offset."""
PAYLOAD_BYTES = 251

TERMINATE_SESSION, RESET_SESSIONS = 1, 2
LIST_DIRECTORY, OPEN_FILE_RO, READ_FILE, CREATE_FILE, WRITE_FILE, REMOVE_FILE = 3, 4, 5, 6, 7, 8
CREATE_DIRECTORY, REMOVE_DIRECTORY, OPEN_FILE_WO, TRUNCATE_FILE, RENAME, CALC_FILE_CRC32 = 9, 10, 11, 12, 13, 14
BURST_READ_FILE = 15
ACK, NAK = 128, 129

ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 3, 4, 7, 10

_NOT_FOUND = (LIST_DIRECTORY, OPEN_FILE_RO, CREATE_FILE, REMOVE_FILE, CREATE_DIRECTORY, REMOVE_DIRECTORY,
              OPEN_FILE_WO, TRUNCATE_FILE, RENAME, CALC_FILE_CRC32)
_IN_SESSION = (READ_FILE, WRITE_FILE, BURST_READ_FILE)


def reply(request: bytes) -> bytes:
    """The payload answering the request payload `request` (251 bytes)."""
    if len(request) < HEADER.size:
        return _packed(0, 0, NAK, 0, ERR_INVALID_DATA_SIZE)
    seq, session, opcode, _size, _req, _burst, _pad, _offset = HEADER.unpack_from(request)
    if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
        return _packed(seq, session, ACK, opcode)
    error = ERR_FILE_NOT_FOUND if opcode in _NOT_FOUND else \
        ERR_INVALID_SESSION if opcode in _IN_SESSION else ERR_UNKNOWN_COMMAND
    return _packed(seq, session, NAK, opcode, error)


def _packed(seq: int, session: int, opcode: int, req_opcode: int, error: int | None = None) -> bytes:
    data = b"" if error is None else bytes([error])
    header = HEADER.pack((seq + 1) & 0xFFFF, session, opcode, len(data), req_opcode, 0, 0, 0)
    return (header + data).ljust(PAYLOAD_BYTES, b"\0")
