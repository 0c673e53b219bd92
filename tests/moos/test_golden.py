"""Every capture in moos-golden decodes to its decoded.json and re-encodes to the same bytes."""
from __future__ import annotations

import json

import pytest

from auvplume.moos import codec

FIELDS = ("id", "msg_type", "data_type", "source", "source_aux", "community", "key",
          "time", "double", "double_aux")


def captures(shared_dir):
    root = shared_dir / "moos-golden"
    found = sorted(root.glob("*/*.decoded.json"))
    if not found:
        pytest.skip("no moos-golden captures")
    return found


def expected_payload(value) -> bytes:
    return bytes.fromhex(value["hex"]) if isinstance(value, dict) else value.encode("utf-8")


def stream_of(decoded_path, direction):
    label = decoded_path.name.removesuffix(".decoded.json")
    raw = (decoded_path.parent / f"{label}.{direction}.bin").read_bytes()
    view = json.loads(decoded_path.read_text())[direction]
    return raw, view


def test_every_capture_decodes_and_reencodes_exactly(shared_dir):
    checked = 0
    for path in captures(shared_dir):
        for direction in ("c2s", "s2c"):
            raw, view = stream_of(path, direction)
            start = 0
            if view["protocol_string"] is not None:
                block = raw[:codec.PROTOCOL_STRING_SIZE]
                assert block.hex() == view["protocol_string"]["raw_hex"]
                assert codec.protocol_matches(block) == (block == codec.PROTOCOL_STRING)
                start = codec.PROTOCOL_STRING_SIZE
            packets = codec.PacketDecoder().feed(raw[start:])
            assert len(packets) == len(view["packets"]), (path, direction)
            for messages, want in zip(packets, view["packets"]):
                where = f"{path.parent.name}/{path.name} {direction} @{want['offset']}"
                assert [len(codec.encode_message(m)) for m in messages] == \
                    [m["length"] for m in want["msgs"]], where
                for message, expected in zip(messages, want["msgs"]):
                    for field in FIELDS:
                        assert getattr(message, field) == expected[field], (where, field)
                    assert message.payload == expected_payload(expected["string"]), where
                    assert len(message.payload) == expected["string_len"]
                packet = codec.encode_packet(messages)
                assert packet == raw[want["offset"]:want["offset"] + want["length"]], where
                checked += 1
    assert checked > 100


@pytest.mark.parametrize("chunk", [1, 7, 76, 8192])
def test_decoder_reassembles_any_chunking(shared_dir, chunk):
    raw, view = stream_of(shared_dir / "moos-golden/cxx_unregister/unreg.decoded.json", "s2c")
    whole = codec.PacketDecoder().feed(raw)
    decoder = codec.PacketDecoder()
    pieces = []
    for i in range(0, len(raw), chunk):
        pieces += decoder.feed(raw[i:i + chunk])
    assert pieces == whole and len(whole) == len(view["packets"])
    assert decoder.buffered == 0


def test_builders_reproduce_the_real_handshake_welcome_and_poison(shared_dir):
    root = shared_dir / "moos-golden"
    hello = (root / "handshake/a.c2s.bin").read_bytes()
    sent_time = codec.PacketDecoder().feed(hello[32:115])[0][0].time
    assert codec.handshake_bytes("golden_a", sent_time) == hello[:115]

    welcome_raw = (root / "handshake/a.s2c.bin").read_bytes()[:100]
    got = codec.PacketDecoder().feed(welcome_raw)[0][0]
    rebuilt = codec.welcome_message(got.double, "golden", "moosgolden", got.time)
    assert codec.encode_packet([rebuilt]) == welcome_raw
    assert codec.welcome_hostname(got) == "moosgolden"

    poison_raw = (root / "poison/b.s2c.bin").read_bytes()
    reason = codec.duplicate_name_reason("golden_dup")
    sent_at = codec.PacketDecoder().feed(poison_raw)[0][0].time
    assert codec.encode_packet([codec.poison_message(reason, sent_at)]) == poison_raw

    beat = codec.PacketDecoder().feed(hello[115:191])[0][0]
    assert codec.encode_packet([codec.timing_message(beat.time)]) == hello[115:191]

    sync_hello = (root / "sync_client/sync.c2s.bin").read_bytes()
    packets = codec.PacketDecoder().feed(sync_hello[32:])
    first, keepalive = packets[0][0], packets[1][0]
    assert codec.handshake_message("golden_sync", first.time, asynchronous=False) == first
    assert codec.null_message(source="golden_sync", db_time=-1.0) == keepalive


def test_wildcard_strings_match_libmoos():
    spec = "AppPattern=*,VarPattern=GOLDEN_W*,Interval=0"
    assert codec.format_wildcard("GOLDEN_W*") == spec
    assert codec.parse_wildcard(spec) == ("*", "GOLDEN_W*", 0.0)
    assert codec.parse_wildcard("varpattern=A?,INTERVAL=0.5,apppattern=p*") == ("p*", "A?", 0.5)
    with pytest.raises(codec.ProtocolError):
        codec.parse_wildcard("VarPattern=X,Interval=soon")
