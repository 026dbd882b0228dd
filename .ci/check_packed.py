"""An independent decoder of elevib's packed encoding (schemas/README.md,
"Packed channels"), written from the format's description with numpy.

Reads a JSON run and the same run written with `--encoding packed`, both
with the MCAP project's Python reader, decodes every `elevib-packed` block
and checks that it yields exactly the JSON run's messages: the same bytes,
sequence numbers and times, on the same topics.
Usage: check_packed.py RUN.mcap RUN-PACKED.mcap
"""

import json
import struct
import sys
from collections import defaultdict
from math import comb

import numpy as np
from mcap.reader import make_reader

FLOAT, INT, UINT, HEADER = 0, 1, 2, 3
SAME, SUM, DIFFERENCE = 16, 17, 18


def key(word: int) -> int:
    """The f64 bits ↔ order-preserving key map (its own inverse)."""
    return word ^ 0x7FFF_FFFF_FFFF_FFFF if word >> 63 else word


def as_float(word: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", key(word)))[0]


def as_word(x: float) -> int:
    if not np.isfinite(x):
        x = 0.0
    return key(struct.unpack("<Q", struct.pack("<d", x))[0])


def predict(kind, code, a, b, own, earlier, i):
    if code == SAME:
        return earlier[a][i]
    if code in (SUM, DIFFERENCE):
        x, y = as_float(earlier[a][i]), as_float(earlier[b][i])
        return as_word(x + y if code == SUM else x - y)
    m = min(code, i)
    weights = [(-1) ** (j + 1) * comb(m, j) for j in range(1, m + 1)]
    if kind == FLOAT:
        p = 0.0
        for j, w in enumerate(weights, start=1):
            p = p + float(w) * as_float(own[i - j])
        return as_word(p)
    return sum(w * own[i - j] for j, w in enumerate(weights, start=1)) % (1 << 64)


def number_text(kind: int, word: int) -> str:
    if kind == FLOAT:
        return json_float(as_float(word))
    if kind == INT:
        return str(word - (1 << 64) if word >> 63 else word)
    return str(word)


def json_float(x: float) -> str:
    """serde_json's text of an f64: the shortest round-trip digits (as
    Python's repr), plain for decimal exponents -5 … 15, else `1.5e-7` or
    `1.5e+16` (sign always, no padding)."""
    r = repr(x)
    if "e" not in r:
        return r
    mantissa, exp = r.split("e")
    exp = int(exp)
    if exp == -5:
        sign = "-" if mantissa.startswith("-") else ""
        digits = mantissa.lstrip("-").replace(".", "")
        return f"{sign}0.0000{digits}"
    return f"{mantissa}e{'+' if exp > 0 else '-'}{abs(exp)}"


def unpack(data: bytes):
    assert data[:4] == b"EVP1", data[:4]
    rows, numbers = struct.unpack_from("<II", data, 4)
    at = 12
    lengths = struct.unpack_from(f"<{numbers + 1}I", data, at)
    at += 4 * (numbers + 1)
    pieces = []
    for n in lengths:
        pieces.append(data[at:at + n].decode())
        at += n
    cols = numbers + 3
    heads = []
    for _ in range(cols):
        kind, code, a, b = struct.unpack_from("<BBII", data, at)
        heads.append((kind, code, a, b))
        at += 10
    planes = np.frombuffer(data, dtype=np.uint8, offset=at).reshape(8, cols, rows)
    assert at + planes.size == len(data)
    # residuals: little-endian bytes from the planes, then zigzag back
    z = np.zeros((cols, rows), dtype=np.uint64)
    for byte in range(8):
        z |= planes[byte].astype(np.uint64) << np.uint64(8 * byte)
    residual = (z >> np.uint64(1)) ^ (np.uint64(0) - (z & np.uint64(1)))
    words = []
    for c, (kind, code, a, b) in enumerate(heads):
        own = []
        for i in range(rows):
            p = predict(kind, code, a, b, own, words, i)
            own.append((p + int(residual[c, i])) % (1 << 64))
        words.append(own)
    out = []
    for i in range(rows):
        text = pieces[0]
        for c in range(3, cols):
            text += number_text(heads[c][0], words[c][i]) + pieces[c - 2]
        out.append((words[0][i], words[1][i], words[2][i], text.encode()))
    return out


def messages(path: str, decode: bool):
    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False):
            if channel.message_encoding == "elevib-packed":
                assert decode, f"{path} has packed channels"
                by_topic[channel.topic] += unpack(m.data)
            else:
                assert channel.message_encoding == "json", channel.message_encoding
                by_topic[channel.topic].append((m.sequence, m.log_time, m.publish_time, m.data))
    return by_topic


def main(json_path: str, packed_path: str) -> int:
    want, got = messages(json_path, False), messages(packed_path, True)
    assert want.keys() == got.keys(), (want.keys(), got.keys())
    n = 0
    for topic, ms in want.items():
        assert len(ms) == len(got[topic]), topic
        for k, (a, b) in enumerate(zip(ms, got[topic])):
            assert a == b, (topic, k, a, b)
            n += 1
        json.loads(got[topic][-1][3])
    print(f"python packed decoder: {n} messages on {len(want)} channels decoded "
          f"byte for byte equal to the JSON run's")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
