"""Length check of serialized (CDR) messages before they go into a bag.

``rclpy.serialization.serialize_message`` returns a buffer sized by Fast CDR's
worst-case estimate: a message can end with bytes that belong to no field
(``sensor_msgs/msg/JointState`` with an empty ``effort``: 76 B, of which the message
occupies 72 B; the 4 extra bytes, like the alignment padding inside it, are
uninitialized memory and differ from call to call). rosbags refuses such a message
("CDR message size mismatch": it allows at most 3 bytes of final alignment), so a bag
that holds one cannot be read. :func:`checked_cdr` therefore parses the message with its
type's definition and

* trims bytes after the message's end (kept: the end rounded up to 4 bytes, the CDR
  final alignment; nothing a field holds is removed);
* rejects, with :class:`CdrLengthError`, a buffer that is not CDR or that ends before
  its declared lengths do (a truncated or garbled message).
"""
import struct

from rosbags.serde import SerdeError

from .typedefs import MessageTypeError

#: CDR encapsulation identifiers rosbags decodes: plain CDR big / little endian.
_ENCAPSULATIONS = (b"\x00\x00", b"\x00\x01")


class CdrLengthError(MessageTypeError):
    """A serialized message is not CDR of its type or is shorter than its declared lengths."""


def cdr_end(typestore, msgtype, data):
    """Offset in ``data`` where the CDR message of type ``msgtype`` ends, bytes.

    Parameters
    ----------
    typestore : rosbags.typesys.store.Typestore
        Has ``msgtype`` registered.
    msgtype : str
        ``pkg/msg/Name``.
    data : bytes-like
        4-byte encapsulation header followed by the message.

    Raises
    ------
    CdrLengthError
        Not CDR, or the message runs past the end of ``data``.
    """
    view = memoryview(data)
    if len(view) < 4 or bytes(view[:2]) not in _ENCAPSULATIONS:
        raise CdrLengthError(f"{msgtype}: {len(view)} B do not start with a CDR encapsulation header")
    msgdef = typestore.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if view[1] else msgdef.deserialize_cdr_be
    try:
        _, pos = func(view[4:], 0, msgdef.cls, typestore)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError, SerdeError) as exc:
        raise CdrLengthError(f"{msgtype}: {len(view)} B are shorter than the lengths the message "
                             f"declares or not valid CDR ({exc})") from None
    end = 4 + pos
    if end > len(view):
        raise CdrLengthError(f"{msgtype}: message ends at byte {end}, past the {len(view)} B received")
    return end


def checked_cdr(typestore, msgtype, data):
    """``data`` without bytes after the message's end (see the module docstring).

    Returns
    -------
    (bytes, int)
        The message to store and how many trailing bytes were removed.

    Raises
    ------
    CdrLengthError
        See :func:`cdr_end`.
    """
    data = bytes(data)
    keep = (cdr_end(typestore, msgtype, data) + 3) & ~3
    if len(data) > keep:
        return data[:keep], len(data) - keep
    return data, 0
