"""The tracker datagram, version 1: one per camera frame, little-endian, 248 bytes.

=========  ======  ==================================================================
offset     type    field
=========  ======  ==================================================================
0          4s      magic ``b"ACTK"``
4          u16     version (1)
6          u16     flags: 1 BALL (a detection this frame), 2 RELEASE (first frame of a
                   new throw), 4 OCCLUDED (the tracker saw the ball vanish behind something)
8          u32     seq, +1 per frame (wraps)
12         u8      number of views that saw the ball (0 without a detection)
13         3x      padding
16         i64     mid-exposure stamp, ns (tracker clock; CLOCK_MONOTONIC on one host)
24         i64     publish stamp, ns (same clock)
32         3 f64   position, m, world frame (harness.protocols)
56         3 f64   velocity, m/s
80         21 f64  covariance of (p, v), 6x6 upper triangle row by row, m^2, m^2/s, m^2/s^2
=========  ======  ==================================================================

A frame without a detection is still sent (BALL clear, numbers NaN): silence means a dead
tracker, not an occluded ball.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

MAGIC = b"ACTK"
VERSION = 1
FLAG_BALL = 1
FLAG_RELEASE = 2
FLAG_OCCLUDED = 4
_FORMAT = struct.Struct("<4sHHIB3xqq3d3d21d")
SIZE = _FORMAT.size
_TRIU = np.triu_indices(6)


class TrackerDecodeError(ValueError):
    """Not a tracker datagram of this version. ``kind``: "decode" or "version"."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class TrackerDatagram:
    seq: int
    flags: int
    n_views: int
    exposure_ns: int  # mid-exposure
    publish_ns: int
    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s
    covariance: np.ndarray  # (6, 6)

    @property
    def has_ball(self) -> bool:
        return bool(self.flags & FLAG_BALL)

    @property
    def is_release(self) -> bool:
        return bool(self.flags & FLAG_RELEASE)


def pack(d: TrackerDatagram) -> bytes:
    cov = np.asarray(d.covariance, dtype=float)[_TRIU]
    return _FORMAT.pack(MAGIC, VERSION, d.flags, d.seq & 0xFFFFFFFF, d.n_views, d.exposure_ns, d.publish_ns,
                        *np.asarray(d.position, dtype=float), *np.asarray(d.velocity, dtype=float), *cov)


def unpack(buf: bytes) -> TrackerDatagram:
    if len(buf) < 6 or buf[:4] != MAGIC:
        raise TrackerDecodeError("decode", f"not a tracker datagram ({len(buf)} bytes, magic {buf[:4]!r})")
    version = struct.unpack_from("<H", buf, 4)[0]
    if version != VERSION:
        raise TrackerDecodeError("version", f"tracker datagram version {version}, this harness reads {VERSION}")
    if len(buf) != SIZE:
        raise TrackerDecodeError("decode", f"tracker datagram of {len(buf)} bytes, expected {SIZE}")
    f = _FORMAT.unpack(buf)
    cov = np.zeros((6, 6))
    cov[_TRIU] = f[13:34]
    cov = cov + np.triu(cov, 1).T
    return TrackerDatagram(seq=f[3], flags=f[2], n_views=f[4], exposure_ns=f[5], publish_ns=f[6],
                           position=np.array(f[7:10]), velocity=np.array(f[10:13]), covariance=cov)
