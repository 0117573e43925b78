"""Readers: normalize recordings (MCAP, ROS bags; one file or several) into one frame table."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.io.batch import Batch
    from ftlog.io.decode import Decoded, decode_batch
    from ftlog.io.info import render_info, session_info
    from ftlog.io.mcap_container import OP_CHUNK, OP_MESSAGE, ChannelInfo, scan_mcap
    from ftlog.io.paths import SESSION_SUFFIXES, is_recording, recordings_in
    from ftlog.io.recording import JointStream, Recording, TopicInfo, WrenchStream
    from ftlog.io.remote import reads
    from ftlog.io.session import (
        Paths,
        RawSession,
        RawTopic,
        WrenchChooser,
        header_stamps,
        is_wanted,
        kind_of,
        open_bag,
        payload_encoding,
        predecode,
        read_raw,
        read_session,
        session_paths,
        to_recording,
        wrench_stream,
    )
    from ftlog.io.stamps import repeats
    from ftlog.io.tf import MAX_TF_MESSAGES, TfEdge, resolve, wrench_in

# sniff, a function named as its module, is imported from it
__all__ = [
    "MAX_TF_MESSAGES",
    "OP_CHUNK",
    "OP_MESSAGE",
    "SESSION_SUFFIXES",
    "Batch",
    "ChannelInfo",
    "Decoded",
    "JointStream",
    "Paths",
    "RawSession",
    "RawTopic",
    "Recording",
    "TfEdge",
    "TopicInfo",
    "WrenchChooser",
    "WrenchStream",
    "decode_batch",
    "header_stamps",
    "is_recording",
    "is_wanted",
    "kind_of",
    "open_bag",
    "payload_encoding",
    "predecode",
    "read_raw",
    "read_session",
    "reads",
    "recordings_in",
    "render_info",
    "repeats",
    "resolve",
    "scan_mcap",
    "session_info",
    "session_paths",
    "to_recording",
    "wrench_in",
    "wrench_stream",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "batch": "Batch",
        "decode": "Decoded decode_batch",
        "info": "render_info session_info",
        "mcap_container": "OP_CHUNK OP_MESSAGE ChannelInfo scan_mcap",
        "paths": "SESSION_SUFFIXES is_recording recordings_in",
        "recording": "JointStream Recording TopicInfo WrenchStream",
        "remote": "reads",
        "session": (
            "Paths RawSession RawTopic WrenchChooser header_stamps is_wanted kind_of open_bag "
            "payload_encoding predecode read_raw read_session session_paths to_recording "
            "wrench_stream"
        ),
        "stamps": "repeats",
        "tf": "MAX_TF_MESSAGES TfEdge resolve wrench_in",
    },
)
