#!/usr/bin/env python3
"""Writes the broken checkpoints of this folder from good.safetensors, a SMAL (pg) checkpoint of
the tiny `signal` env (`smal train --env signal --steps 40` with hidden = 4, g_dim = 4,
h_dim = 2, m_dim = 2, buffer = 64, batch = 8). Each file has one defect; tests/bad_corpus.rs
gives each to `smal eval` and checks the message (tests/data/bad/cases.toml)."""
import json, os, struct

here = os.path.dirname(os.path.abspath(__file__))
good = open(os.path.join(here, "good.safetensors"), "rb").read()
n = struct.unpack("<Q", good[:8])[0]
header = json.loads(good[8:8 + n])
data = good[8 + n:]


def write(name, b):
    open(os.path.join(here, name), "wb").write(b)


def pack(hdr, body):
    """A safetensors file: header length, header JSON (padded to 8 bytes), data."""
    text = json.dumps(hdr, separators=(",", ":"))
    text += " " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text.encode() + body


def without_crc(hdr):
    """The header with the metadata's "crc32" member dropped: loads without the checksum, as
    files written before it did, so that the defects below reach the later checks."""
    h = json.loads(json.dumps(hdr))
    meta = json.loads(h["__metadata__"]["config"])
    meta.pop("crc32")
    h["__metadata__"]["config"] = json.dumps(meta, separators=(",", ":"))
    return h, meta


def with_meta(hdr, meta):
    h = json.loads(json.dumps(hdr))
    h["__metadata__"]["config"] = json.dumps(meta, separators=(",", ":"))
    return h


write("empty.safetensors", b"")
write("truncated.safetensors", good[: len(good) // 2])
write("text.safetensors", b"this is a note, not a checkpoint\n")
write("header_too_long.safetensors", struct.pack("<Q", 1 << 60) + good[8:])
write("header_not_json.safetensors", struct.pack("<Q", 16) + b"{not json at all" + data)
# one flipped bit in the last tensor byte: the CRC-32 catches it
flipped = bytearray(good)
flipped[-1] ^= 0x01
write("flipped_byte.safetensors", bytes(flipped))
# a longer file than the tensors cover
write("trailing_bytes.safetensors", good + b"\0" * 16)
h = json.loads(json.dumps(header))
h["__metadata__"]["config"] = h["__metadata__"]["config"].replace('"crc32":"', '"crc32":"zz', 1)
write("crc_not_hex.safetensors", pack(h, data))
h = json.loads(json.dumps(header))
del h["__metadata__"]
write("no_metadata.safetensors", pack(h, data))
h = json.loads(json.dumps(header))
h["__metadata__"]["config"] = "{\"crc32\":\"00000000\",\"config\":"
write("metadata_cut.safetensors", pack(h, data))
# the defects below are in files without a checksum
h, meta = without_crc(header)
name = "param.agent.f.l1.weight"  # shape [4, 4]
h[name]["shape"] = [2, 8]
write("shape_mismatch.safetensors", pack(h, data))
h, meta = without_crc(header)
h[name]["dtype"] = "I32"
write("dtype_mismatch.safetensors", pack(h, data))
h, meta = without_crc(header)
h["param.agent.f.l1.wieght"] = h.pop(name)
write("renamed_tensor.safetensors", pack(h, data))
h, meta = without_crc(header)
meta["config"]["run"]["algo"]["hidden"] = 8
write("config_disagrees.safetensors", pack(with_meta(h, meta), data))
h, meta = without_crc(header)
meta["config"]["run"]["env_toml"] = "n_agentz = 3"
write("bad_env_config.safetensors", pack(with_meta(h, meta), data))
h, meta = without_crc(header)
meta["config"]["replay_lens"]["obs"] = 999
write("replay_lengths.safetensors", pack(with_meta(h, meta), data))
h, meta = without_crc(header)
meta["config"]["run"]["algo"]["learner"] = "qlearning"
write("unknown_learner.safetensors", pack(with_meta(h, meta), data))
h, meta = without_crc(header)
meta["config"]["run"]["env"] = "no_such_env"
write("unknown_env.safetensors", pack(with_meta(h, meta), data))
h, meta = without_crc(header)
meta["rng"]["seed"] = "xyz"
write("bad_rng.safetensors", pack(with_meta(h, meta), data))
