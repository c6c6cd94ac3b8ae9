"""The LX bus-servo packet format against the manufacturer's manual, and the stream parser."""

import pytest

from ffksm_lite.rig.protocol import Command, Packet, PacketReader, ProtocolError, checksum, decode, encode, pack_u16, s16


def test_move_packet_matches_the_manual_example():
    # the manual's example: servo 1 to position 500 in 1000 ms
    frame = encode(1, Command.MOVE_TIME_WRITE, pack_u16(500) + pack_u16(1000))
    assert frame == bytes([0x55, 0x55, 0x01, 0x07, 0x01, 0xF4, 0x01, 0xE8, 0x03, 0x16])


def test_checksum_is_the_inverted_low_byte_of_the_sum():
    body = bytes([0x01, 0x03, Command.POS_READ])
    assert checksum(body) == (~(1 + 3 + 28)) & 0xFF == 0xDF
    assert encode(1, Command.POS_READ) == bytes([0x55, 0x55, 0x01, 0x03, 0x1C, 0xDF])


def test_length_counts_parameters_plus_three_and_16_bit_values_are_little_endian():
    frame = encode(3, Command.ANGLE_LIMIT_WRITE, pack_u16(120) + pack_u16(880))
    assert frame[3] == 3 + 4 and frame[5:9] == bytes([120, 0, 0x70, 0x03])
    assert s16(bytes([0xF6, 0xFF])) == -10  # a position read past the end is negative


def test_decode_names_what_is_wrong():
    good = encode(2, Command.TEMP_READ, bytes([40]))
    assert decode(good) == Packet(2, Command.TEMP_READ, bytes([40]))
    with pytest.raises(ProtocolError, match="checksum"):
        decode(good[:-1] + bytes([good[-1] ^ 1]))
    with pytest.raises(ProtocolError, match="header"):
        decode(b"\x54" + good[1:])
    with pytest.raises(ProtocolError, match="length"):
        decode(good + b"\x00")
    with pytest.raises(ValueError, match="servo id"):
        encode(255, Command.POS_READ)


def test_reader_skips_noise_waits_for_partial_packets_and_drops_corrupt_ones():
    a = encode(1, Command.POS_READ, pack_u16(500))
    b = encode(2, Command.VIN_READ, pack_u16(7400))
    bad = a[:-1] + bytes([a[-1] ^ 0xFF])
    r = PacketReader()
    assert r.feed(b"\x00\x13" + bad + b[:4]) == []
    assert r.feed(b[4:] + a) == [decode(b), decode(a)]
    assert len(r.errors) == 1 and "checksum" in r.errors[0]
