"""A block's MCAP Message records in file order, assembled by a compiled kernel.

For each sample: its ``/cdpr/trajectory`` record, the rare records of rank 0 (the static
transforms), the periodic ones stamped from their templates (effector /tf, pose, cables,
when the sample is on their decimation), then the rare records of higher rank (paths,
events). The kernel takes its inputs as named tuples of arrays.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .messages import Template
from .schema import MSG_HEAD_SIZE


class Samples(NamedTuple):
    """A block's samples as the kernel reads them, K samples."""

    traj: np.ndarray        # (K, record bytes) uint8: the trajectory records
    times_ns: np.ndarray    # (K,) int64: log time
    sec: np.ndarray         # (K,) int64: log time, whole seconds
    nsec: np.ndarray        # (K,) int64: log time, nanoseconds within the second
    pos_bits: np.ndarray    # (K, 3) int64: effector position, the bits of the float64 m
    viz: np.ndarray         # (K,) bool: the effector /tf and the pose are due
    marker: np.ndarray      # (K,) bool: the cables are due


class Packed(NamedTuple):
    """Messages with their bytes end to end; one row per message, T of them."""

    data: np.ndarray        # uint8: every message's bytes, end to end
    start: np.ndarray       # (T,) int64: where each message starts in data
    length: np.ndarray      # (T,) int64: its length
    channel: np.ndarray     # (T,) int64: its channel id
    outer_tag: np.ndarray   # (T,) int64 templates: tag of the wrapping field, -1 = none
    vec: np.ndarray         # int64 templates: offsets of the sentinel triples, all templates
    n_vec: np.ndarray       # (T,) int64 templates: sentinel triples per template
    sample: np.ndarray      # (T,) int64 rare messages: position in the block
    rank: np.ndarray        # (T,) int64 rare messages: order among those of one sample


class Placed(NamedTuple):
    """Where the kernel put the records: the bytes and, per message, where it is."""

    out: np.ndarray         # uint8: the block's records, end to end
    group_end: np.ndarray   # (K,) int64: end of each sample's records in out
    msg_channel: np.ndarray  # (M,) int64: channel of each non-trajectory message
    msg_offset: np.ndarray  # (M,) int64: its offset in out
    msg_sample: np.ndarray  # (M,) int64: its sample's position in the block


_NONE = np.zeros(0, np.int64)


def pack_templates(periodic: tuple[Template, ...]) -> Packed:
    lengths = np.array([len(t.const) for t in periodic], np.int64)
    return Packed(np.frombuffer(b"".join(t.const for t in periodic), np.uint8),
                  np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64), lengths,
                  np.array([t.channel for t in periodic], np.int64),
                  np.array([t.outer_tag for t in periodic], np.int64),
                  np.array([o for t in periodic for o in t.vec_offsets], np.int64),
                  np.array([len(t.vec_offsets) for t in periodic], np.int64), _NONE, _NONE)


def _pack_rare(rare: list[tuple[int, int, int, bytes]]) -> Packed:
    lengths = np.array([len(r[3]) for r in rare], np.int64)
    return Packed(np.frombuffer(b"".join(r[3] for r in rare) or b"\0", np.uint8),
                  np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64), lengths,
                  np.array([r[2] for r in rare], np.int64), _NONE, _NONE, _NONE,
                  np.array([r[0] for r in rare], np.int64),
                  np.array([r[1] for r in rare], np.int64))


def block_records(arr: np.ndarray, index: np.ndarray, times: np.ndarray, position: np.ndarray,
                  viz_every: int, marker_every: int, periodic: Packed,
                  rare: list[tuple[int, int, int, bytes]], seq: np.ndarray):
    """The block's records in file order, as :meth:`.chunks.ChunkWriter.add_block` wants
    them: the bytes, the end of each sample's group of records, and per channel (log
    times, offsets). arr: the trajectory records; periodic: :func:`pack_templates`;
    rare: :func:`.messages.rare_messages`; seq: next sequence number per channel (advanced)."""
    k = len(arr)
    rec = arr.dtype.itemsize
    viz = (index % viz_every == 0)
    mk = (index % marker_every == 0)
    rare_p = _pack_rare(rare)
    tpl_len = periodic.length
    per_msg = MSG_HEAD_SIZE + 6 + 14         # record head, outer prefix, timestamp field
    n_msgs = 2 * int(viz.sum()) + int(mk.sum()) + len(rare)
    size = (k * rec + int(viz.sum()) * (2 * per_msg + tpl_len[0] + tpl_len[1])
            + int(mk.sum()) * (per_msg + tpl_len[2]) + int(rare_p.length.sum())
            + len(rare) * per_msg)
    sec, nsec = np.divmod(times, np.uint64(1_000_000_000))
    samples = Samples(arr.view(np.uint8).reshape(k, rec), times.view(np.int64),
                      sec.astype(np.int64), nsec.astype(np.int64),
                      np.ascontiguousarray(position, np.float64).view(np.int64), viz, mk)
    dst = Placed(np.empty(size, np.uint8), np.empty(k, np.int64), np.empty(n_msgs, np.int64),
                 np.empty(n_msgs, np.int64), np.empty(n_msgs, np.int64))
    n = _build_block(samples, periodic, rare_p, seq, dst)
    group_end = dst.group_end
    traj_off = np.empty(k, np.int64)         # each group starts with the trajectory record
    traj_off[0] = 0
    traj_off[1:] = group_end[:-1]
    entries = {int(arr["ch"][0]): (times, traj_off)}
    for c in np.unique(dst.msg_channel).tolist():
        sel = dst.msg_channel == c
        entries[c] = (times[dst.msg_sample[sel]], dst.msg_offset[sel])
    return memoryview(dst.out[:n]), group_end, entries


@njit(cache=True, inline="always")
def _put_varint(out, p: int, v: int) -> int:
    while v >= 128:
        out[p] = (v & 127) | 128
        v >>= 7
        p += 1
    out[p] = v
    return p + 1


@njit(cache=True, inline="always")
def _varint_size(v: int) -> int:
    n = 1
    while v >= 128:
        v >>= 7
        n += 1
    return n


@njit(cache=True, inline="always")
def _put_le(out, p: int, v: int, nbytes: int) -> int:
    for b in range(nbytes):
        out[p + b] = (v >> (8 * b)) & 255
    return p + nbytes


@njit(cache=True, inline="always")
def _put_head(out, p: int, payload: int, channel: int, seq: int, t: int) -> int:
    """MCAP Message record header: opcode, record length, channel, sequence, 2 times."""
    out[p] = 5
    p = _put_le(out, p + 1, 22 + payload, 8)
    p = _put_le(out, p, channel, 2)
    p = _put_le(out, p, seq & 0xFFFFFFFF, 4)
    p = _put_le(out, p, t, 8)
    return _put_le(out, p, t, 8)


@njit(cache=True, inline="always")
def _timestamp_size(sec: int, nsec: int) -> int:
    """Bytes of a google.protobuf.Timestamp's fields (zeros are left out)."""
    n = 0
    if sec != 0:
        n += 1 + _varint_size(sec)
    if nsec != 0:
        n += 1 + _varint_size(nsec)
    return n


@njit(cache=True, inline="always")
def _put_timestamp(out, p: int, sec: int, nsec: int, size: int) -> int:
    """Field 1 (timestamp) of the stamped message, ``size`` from :func:`_timestamp_size`."""
    out[p] = 0x0A
    out[p + 1] = size
    p += 2
    if sec != 0:
        out[p] = 0x08
        p = _put_varint(out, p + 1, sec)
    if nsec != 0:
        out[p] = 0x10
        p = _put_varint(out, p + 1, nsec)
    return p


@njit(cache=True)
def _build_block(s, tpl, rare, seq, dst) -> int:
    """Write the records of a block in file order (s: Samples, tpl and rare: Packed,
    dst: Placed); return the byte count. Fills dst.group_end and, for every
    non-trajectory message, its channel, offset and sample position."""
    out = dst.out
    k, rec = s.traj.shape
    n_tpl = tpl.length.shape[0]
    vec0 = np.zeros(n_tpl, np.int64)
    for q in range(1, n_tpl):
        vec0[q] = vec0[q - 1] + tpl.n_vec[q - 1]
    p = 0
    m = 0
    j = 0
    n_rare = rare.sample.shape[0]
    for i in range(k):
        out[p:p + rec] = s.traj[i]
        p += rec
        t = s.times_ns[i]
        for stage in range(2):
            # rare records: rank 0 before the periodic ones, the rest after
            while j < n_rare and rare.sample[j] == i and (stage == 1 or rare.rank[j] == 0):
                c = rare.channel[j]
                dst.msg_channel[m], dst.msg_offset[m], dst.msg_sample[m] = c, p, i
                m += 1
                n = rare.length[j]
                p = _put_head(out, p, n, c, seq[c], t)
                seq[c] += 1
                out[p:p + n] = rare.data[rare.start[j]:rare.start[j] + n]
                p += n
                j += 1
            if stage == 1:
                break
            for q in range(n_tpl):
                if not (s.marker[i] if q == 2 else s.viz[i]):
                    continue
                # the template stamped: record head, outer field prefix (if any), the
                # timestamp, the template's bytes with the effector position patched in
                c = tpl.channel[q]
                dst.msg_channel[m], dst.msg_offset[m], dst.msg_sample[m] = c, p, i
                m += 1
                ts_size = _timestamp_size(s.sec[i], s.nsec[i])
                length = tpl.length[q]
                inner = 2 + ts_size + length
                outer = tpl.outer_tag[q]
                payload = inner if outer < 0 else 1 + _varint_size(inner) + inner
                p = _put_head(out, p, payload, c, seq[c], t)
                seq[c] += 1
                if outer >= 0:
                    out[p] = outer
                    p = _put_varint(out, p + 1, inner)
                p = _put_timestamp(out, p, s.sec[i], s.nsec[i], ts_size)
                s0 = tpl.start[q]
                out[p:p + length] = tpl.data[s0:s0 + length]
                for v in range(tpl.n_vec[q]):
                    o = p + tpl.vec[vec0[q] + v]
                    for d in range(3):
                        _put_le(out, o + 1 + 9 * d, s.pos_bits[i, d], 8)
                p += length
        dst.group_end[i] = p
    return p
