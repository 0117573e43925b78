"""A seeded corpus of broken recordings, made from a valid session (issue 5)."""

from __future__ import annotations

import shutil
import sqlite3
import struct
from pathlib import Path

import numpy as np
import zstandard
from mcap.writer import CompressionType

from . import formats


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level records of a valid MCAP."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op = data[pos]
        length = struct.unpack_from("<Q", data, pos + 1)[0]
        out.append((pos, op, length))
        pos += 9 + length
    return out


def _bomb(declared: int) -> bytes:
    """An MCAP whose one chunk inflates 1 GiB of zeros from a few kB, declaring ``declared``."""
    comp = zstandard.ZstdCompressor(level=19).compressobj()
    block = bytes(1 << 20)
    payload = b"".join(comp.compress(block) for _ in range(1024)) + comp.flush()
    comp_s = b"zstd"
    body = (
        struct.pack("<QQQI", 0, 1, declared, 0)
        + struct.pack("<I", len(comp_s))
        + comp_s
        + struct.pack("<Q", len(payload))
        + payload
    )
    header = bytes([1]) + struct.pack("<Q", 8) + struct.pack("<I", 0) + struct.pack("<I", 0)
    chunk = bytes([6]) + struct.pack("<Q", len(body)) + body
    return b"\x89MCAP0\r\n" + header + chunk + b"\x89MCAP0\r\n"


def make_corpus(src: Path, out: Path, seed: int = 0) -> list[Path]:
    """Write the corpus into ``out``; returns its paths (files and bag folders)."""
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    msgs = formats.load(src, 1_765_000_004_000_000_000)
    good = formats.write_mcap(
        msgs, out / "good.mcap", compression=CompressionType.ZSTD, chunk_size=64 * 1024
    )
    data = good.read_bytes()
    recs = _records(data)
    paths = [good]

    def put(name: str, blob: bytes) -> None:
        p = out / name
        p.write_bytes(blob)
        paths.append(p)

    for k, cut in enumerate([*sorted(rng.integers(9, len(data) - 1, 14).tolist()), 8, 20]):
        put(f"cut_{k:02d}.mcap", data[:cut])
    chunks = [r for r in recs if r[1] == 6]
    for k in range(8):
        pos, _, length = chunks[int(rng.integers(len(chunks)))]
        at = pos + 9 + int(rng.integers(0, length))
        b = bytearray(data)
        b[at] ^= 0xFF
        put(f"flip_chunk_{k}.mcap", bytes(b))
    for k in range(4):  # flips in record headers (opcode or length)
        pos, _, _ = recs[int(rng.integers(len(recs)))]
        b = bytearray(data)
        b[pos + int(rng.integers(0, 9))] ^= 0x5A
        put(f"flip_header_{k}.mcap", bytes(b))
    for k, (pos, _, length) in enumerate(chunks[:2]):
        b = bytearray(data)
        b[pos : pos + 9 + length] = bytes(9 + length)
        put(f"zeroed_{k}.mcap", bytes(b))
    for big in (2**31, 2**62, 2**63, 2**64 - 1):
        pos, _, _ = chunks[0]
        b = bytearray(data)
        struct.pack_into("<Q", b, pos + 1, big)
        put(f"length_{big.bit_length()}.mcap", bytes(b))
        b = bytearray(data)  # the chunk's declared uncompressed size
        struct.pack_into("<Q", b, pos + 9 + 16, big)
        put(f"usize_{big.bit_length()}.mcap", bytes(b))
    b = bytearray(data)
    pos, _, _ = chunks[0]
    b[pos + 9 + 32 : pos + 9 + 36] = b"zzzz"  # an unknown compression of the same length
    put("unknown_compression.mcap", bytes(b))
    put("bomb_declared_small.mcap", _bomb(1000))
    put("bomb_declared_1gib.mcap", _bomb(1 << 30))
    put("wrong_magic.mcap", b"\x89PNG\r\n\x1a\n" + data[8:])
    put("text.mcap", b"not a recording\n" * 100)
    put("empty.mcap", b"")
    put("magic_only.mcap", data[:8])
    # ROS 1 bags
    bag = formats.write_rosbag1(msgs, out / "good.bag", "lz4")
    braw = bag.read_bytes()
    paths.append(bag)
    for k, cut in enumerate(sorted(rng.integers(13, len(braw) - 1, 5).tolist())):
        put(f"bag_cut_{k}.bag", braw[:cut])
    b = bytearray(braw)
    for at in rng.integers(len(braw) - 4000, len(braw), 40):  # the index at the end
        b[int(at)] ^= 0xFF
    put("bag_index_flipped.bag", bytes(b))
    # ROS 2 bags
    r2 = formats.write_rosbag2(msgs, out / "ros2_good", "sqlite3")
    paths.append(r2)
    broken = out / "ros2_broken_db"
    shutil.copytree(r2, broken)
    db = next(broken.glob("*.db3"))
    raw = bytearray(db.read_bytes())
    for at in rng.integers(100, len(raw), 200):
        raw[int(at)] ^= 0xFF
    db.write_bytes(bytes(raw))
    paths.append(broken)
    nometa = out / "ros2_no_metadata"
    shutil.copytree(r2, nometa)
    (nometa / "metadata.yaml").unlink()
    paths.append(nometa)
    missing = out / "ros2_missing_file"
    shutil.copytree(r2, missing)
    next(missing.glob("*.db3")).unlink()
    paths.append(missing)
    wal = out / "ros2_with_wal"
    shutil.copytree(r2, wal)
    dbw = next(wal.glob("*.db3"))
    con = sqlite3.connect(dbw)  # leave a real WAL beside the database, as a killed recorder
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA wal_autocheckpoint=0")
    con.execute("CREATE TABLE IF NOT EXISTS ftlog_probe(x)")
    con.execute("INSERT INTO ftlog_probe VALUES (1)")
    con.commit()
    shutil.copy(dbw, out / "_db_copy")
    shutil.copy(Path(str(dbw) + "-wal"), out / "_wal_copy")
    con.close()
    shutil.copy(out / "_db_copy", dbw)  # closing checkpointed it: put the WAL state back
    shutil.copy(out / "_wal_copy", Path(str(dbw) + "-wal"))
    (out / "_db_copy").unlink()
    (out / "_wal_copy").unlink()
    paths.append(wal)
    return paths
