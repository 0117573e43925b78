"""Recordings and outputs in object storage (S3, GCS, Azure, HTTP(S), ``file://``) through
fsspec: URLs (:mod:`ftlog.storage.url`), ranged reads with retries
(:mod:`ftlog.storage.remote`) and outputs written whole or not at all
(:mod:`ftlog.storage.outputs`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ftlog._lazy import attach

if TYPE_CHECKING:
    from ftlog.storage.outputs import output_dir, output_file
    from ftlog.storage.remote import (
        RangedFile,
        RemoteObject,
        download_tree,
        exists,
        identity,
        local_copy,
        size_of,
        stat,
    )
    from ftlog.storage.sessions import find_urls, recordings_at
    from ftlog.storage.url import (
        is_url,
        join,
        name,
        nest,
        options,
        parse_option,
        redact,
        set_options,
        stem,
        using,
    )

__all__ = [
    "RangedFile",
    "RemoteObject",
    "download_tree",
    "exists",
    "find_urls",
    "identity",
    "is_url",
    "join",
    "local_copy",
    "name",
    "nest",
    "options",
    "output_dir",
    "output_file",
    "parse_option",
    "recordings_at",
    "redact",
    "set_options",
    "size_of",
    "stat",
    "stem",
    "using",
]

__getattr__, __dir__ = attach(
    __name__,
    {
        "outputs": "output_dir output_file",
        "remote": "RangedFile RemoteObject download_tree exists identity local_copy size_of stat",
        "sessions": "find_urls recordings_at",
        "url": "is_url join name nest options parse_option redact set_options stem using",
    },
)
