"""URLs where a path is taken: which strings are URLs, their file system (fsspec) with the
user's storage options, their names, and error text with every secret taken out.

Credentials come from the file systems' standard chains (environment, profiles, instance
roles; ``AWS_ENDPOINT_URL`` for an on-premises S3), and from ``--storage-option key=value``
(:func:`set_options`); neither is ever written into an output, a log line or a message:
:func:`redact` takes the option values and a URL's user info and query out of any text.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from ftlog.errors import FtlogError

__all__ = [
    "EXTRAS",
    "SECRET_WORDS",
    "StorageError",
    "filesystem",
    "is_url",
    "join",
    "name",
    "nest",
    "options",
    "parse_option",
    "protocol",
    "redact",
    "set_options",
    "stem",
    "using",
]

_SCHEME = re.compile(r"^([a-zA-Z][a-zA-Z0-9+.-]+)://")
#: the extra that brings each protocol's file system
EXTRAS = {
    "s3": "s3",
    "s3a": "s3",
    "gs": "gcs",
    "gcs": "gcs",
    "az": "azure",
    "abfs": "azure",
    "abfss": "azure",
    "adl": "azure",
    "http": "http",
    "https": "http",
}
#: storage options whose values are never shown (any option whose name holds one of these)
SECRET_WORDS = ("key", "secret", "token", "password", "credential", "sas", "signature", "conn")

_OPTIONS: dict[str, Any] = {}


class StorageError(FtlogError):
    """An object store cannot be reached or used (layer ``ftlog.storage``)."""


def is_url(x: object) -> bool:
    """Whether ``x`` is a URL string (``s3://…``, ``file://…``), not a local path."""
    return isinstance(x, str) and _SCHEME.match(x) is not None


def protocol(url: str) -> str:
    m = _SCHEME.match(url)
    return m[1].lower() if m else "file"


def parse_option(text: str) -> tuple[str, Any]:
    """``key=value`` as given to ``--storage-option``; ``true``/``false`` and integers are
    typed, a dotted key (``client_kwargs.region_name``) nests."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"expected KEY=VALUE, got {redact(text)!r}")
    v: Any = value
    if value.lower() in ("true", "false"):
        v = value.lower() == "true"
    elif re.fullmatch(r"-?\d+", value):
        v = int(value)
    return key, v


def nest(pairs: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` as ``{"a": {"b": 1}}``."""
    out: dict[str, Any] = {}
    for key, v in pairs.items():
        *head, last = key.split(".")
        d = out
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v
    return out


def set_options(options: Mapping[str, Any]) -> None:
    """The storage options every URL of this process is opened with (fsspec's keyword
    arguments of the URL's file system)."""
    _OPTIONS.clear()
    _OPTIONS.update(options)


def options() -> dict[str, Any]:
    return dict(_OPTIONS)


@contextlib.contextmanager
def using(opts: Mapping[str, Any] | None) -> Iterator[None]:
    """The storage options ``opts`` for the duration (a batch worker's session)."""
    before = options()
    if opts is not None:
        set_options(opts)
    try:
        yield
    finally:
        set_options(before)


def filesystem(url: str) -> tuple[Any, str]:
    """The fsspec file system of ``url`` and the path inside it.

    Raises
    ------
    StorageError
        When the protocol's file system is not installed, or not known.
    """
    try:
        import fsspec.core
    except ImportError:  # pragma: no cover - a runtime dependency
        raise StorageError("URLs need fsspec: pip install fsspec") from None
    proto = protocol(url)
    flat: dict[str, Any] = nest(_OPTIONS)
    if proto in ("s3", "s3a"):
        # retries are s3fs's (connection errors, throttling) and ftlog's, not botocore's too
        flat.setdefault("config_kwargs", {}).setdefault(
            "retries", {"max_attempts": 1, "mode": "standard"}
        )
    try:
        fs, path = fsspec.core.url_to_fs(url, **flat)
    except ImportError:
        extra = EXTRAS.get(proto)
        hint = f"pip install 'ftlog[{extra}]'" if extra else "install its fsspec file system"
        raise StorageError(f"{proto}:// URLs need their file system: {hint}") from None
    except ValueError as exc:
        raise StorageError(f"{redact(url)}: {redact(str(exc))}") from None
    return fs, path


def redact(text: str) -> str:
    """``text`` with every URL's user info and query, and the values of secret storage
    options, replaced by ``***``."""
    text = re.sub(r"([a-zA-Z][a-zA-Z0-9+.-]+://)[^/@\s]*@", r"\1***@", text)
    text = re.sub(r"([a-zA-Z][a-zA-Z0-9+.-]+://[^\s?]*)\?[^\s'\"]*", r"\1?***", text)
    for value in [*_secrets(_OPTIONS), *_env_secrets()]:
        text = text.replace(value, "***")
    return text


def _env_secrets() -> Iterator[str]:
    """The values of the environment's credentials (``AWS_SECRET_ACCESS_KEY``…)."""
    for k, v in os.environ.items():
        words = ("SECRET", "TOKEN", "PASSWORD", "ACCOUNT_KEY", "ACCESS_KEY", "SAS")
        if any(w in k.upper() for w in words) and len(v) >= 8:
            yield v


def _secrets(opts: Mapping[str, Any], secret: bool = False) -> Iterator[str]:
    for k, v in opts.items():
        s = secret or any(w in k.lower() for w in SECRET_WORDS)
        if isinstance(v, Mapping):
            yield from _secrets(v, s)
        elif s and isinstance(v, str) and len(v) >= 4:
            yield v


def join(url: str, *parts: str) -> str:
    """``url`` with ``parts`` appended, one ``/`` between each."""
    return "/".join([url.rstrip("/"), *(p.strip("/") for p in parts)])


def name(x: str | Path) -> str:
    """The last part of a path or URL (``s3://b/fleet/s1.mcap`` -> ``s1.mcap``)."""
    if is_url(x):
        return str(x).rstrip("/").rsplit("/", 1)[-1]
    return Path(x).name


def stem(x: str | Path) -> str:
    """:func:`name` without its last suffix, as :attr:`pathlib.Path.stem`."""
    return Path(name(x)).stem if "." in name(x).lstrip(".") else name(x)
