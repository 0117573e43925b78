"""Recordings and outputs in object storage (S3, GCS, Azure, HTTP(S), ``file://``) through
fsspec: URLs (:mod:`ftlog.storage.url`), ranged reads with retries
(:mod:`ftlog.storage.remote`) and outputs written whole or not at all
(:mod:`ftlog.storage.outputs`)."""
