"""The DBC and its codec: scaling, checksum, counters and the typed frame errors.

Expected values come from the DBC's scaling (duty 0.0005 per bit, 12-bit signed; speed 1 rpm,
int16; current 0.01 A, int16; voltage 0.01 V, 12-bit unsigned) and from the published CRC-8
check value, not from running the encoder.
"""
import math
import random
from pathlib import Path

import can
import cantools
import pytest

from lancelet_ros.canbus.protocol import (
    FAULT_SIGNALS,
    ChecksumError,
    CommandFrame,
    CounterCheck,
    CounterJumpError,
    CounterRepeatError,
    Fault,
    FrameCodec,
    FrameError,
    FrameTypeError,
    HeartbeatFrame,
    LengthError,
    NodeState,
    Protocol,
    SignalRangeError,
    StatusFrame,
    UnknownIdError,
    crc8_sae_j1850,
    frame_checksum,
)
from lancelet_ros.paths import config_path


@pytest.fixture(scope='module')
def proto():
    return Protocol()


def test_frame_codec_gives_cantools_bytes_and_values_for_every_message(proto):
    # the fast codec of the nodes against cantools itself, over each signal's whole raw range
    rng = random.Random(7)
    for m in proto.db.messages:
        codec = FrameCodec.for_message(m)
        assert type(codec) is FrameCodec, m.name       # every message of this DBC qualifies
        for _ in range(300):
            raw = {s.name: rng.randint(-(1 << (s.length - 1)) if s.is_signed else 0,
                                       (1 << (s.length - (1 if s.is_signed else 0))) - 1)
                   for s in m.signals}
            values = {s.name: s.conversion.raw_to_scaled(raw[s.name], False) for s in m.signals}
            data = codec.encode(values)
            assert bytes(data) == m.encode(values, scaling=True, padding=False, strict=False)
            assert codec.decode(bytes(data)) == m.decode(bytes(data), decode_choices=False)
        payload = bytes(rng.getrandbits(8) for _ in range(m.length))
        assert codec.decode(payload) == m.decode(payload, decode_choices=False)


def test_frame_codec_refuses_a_value_that_does_not_fit(proto):
    m = proto.db.get_message_by_name('MOTOR_STATUS_0')
    values = {s.name: 0 for s in m.signals}
    values['Speed'] = 40000.0                            # int16 rpm
    with pytest.raises(ValueError, match='Speed'):
        FrameCodec.for_message(m).encode(values)


def test_dbc_loads_with_both_nodes_and_standard_ids():
    db = cantools.database.load_file(config_path('lancelet_motor.dbc'), strict=True)
    assert {n.name for n in db.nodes} == {'MAIN_BOARD', 'MOTOR_BOARD'}
    assert all(not m.is_extended_frame and m.frame_id <= 0x7FF for m in db.messages)
    assert db.get_message_by_name('MOTOR_COMMAND').senders == ['MAIN_BOARD']
    for jet in range(4):
        assert db.get_message_by_name(f'MOTOR_STATUS_{jet}').senders == ['MOTOR_BOARD']
    # Resolution requirement: at least 1/2000 of full duty per bit.
    assert db.get_message_by_name('MOTOR_COMMAND').get_signal_by_name('Duty0').scale <= 1 / 2000


def test_enums_match_dbc_value_tables(proto):
    db = proto.db
    choices = db.get_message_by_name('MAIN_HEARTBEAT').get_signal_by_name('State').choices
    assert {int(k): str(v) for k, v in choices.items()} == {s.value: s.name for s in NodeState}
    status = db.get_message_by_name('MOTOR_STATUS_0')
    # Fault bits in DBC order are the IntFlag's bit order.
    starts = {name: status.get_signal_by_name(name).start for name in FAULT_SIGNALS.values()}
    first = min(starts.values())
    for bit, name in FAULT_SIGNALS.items():
        assert 1 << (starts[name] - first) == int(bit)
        assert dict(status.get_signal_by_name(name).choices) == {1: 'FAULT', 0: 'OK'}


def test_crc8_sae_j1850_check_value():
    # Catalogue check value of CRC-8/SAE-J1850 for ASCII "123456789".
    assert crc8_sae_j1850(b'123456789') == 0x4B


def test_checksum_covers_the_id():
    payload = bytes(7)
    assert frame_checksum(0x100, payload) != frame_checksum(0x110, payload)


def test_command_wire_bits(proto):
    # Duty0 = -1 -> raw -2000 -> 12-bit two's complement 0x830; Duty1 = +1 -> raw 2000 = 0x7D0.
    msg = proto.encode_command([-1.0, 1.0, 0.0, 0.0], counter=5)
    assert msg.arbitration_id == 0x100 and not msg.is_extended_id and msg.dlc == 8
    raw = int.from_bytes(bytes(msg.data), 'little')
    assert raw & 0xFFF == 0x830
    assert (raw >> 12) & 0xFFF == 0x7D0
    assert (raw >> 48) & 0xF == 5


@pytest.mark.parametrize('duties', [
    (-1.0, 1.0, -1.0, 1.0),          # extremes
    (0.0005, -0.0005, 0.0, 0.3215),  # one bit each way, zero, 643 bits
    (0.5, -0.25, 0.75, -0.999),
])
def test_command_round_trip(proto, duties):
    frame = proto.decode(proto.encode_command(duties, counter=9))
    assert isinstance(frame, CommandFrame) and frame.counter == 9
    assert frame.duties == pytest.approx(duties, abs=1e-12)


def test_command_quantisation_is_half_a_bit(proto):
    # 1.52 bits (0.00076) rounds to 2 bits (0.001): the error is under half a bit (0.00025).
    # Truncation would give 1 bit on the positive side (toward zero or floor alike) and 1 bit
    # on the negative side toward zero, an error of 0.52 bit; 1.48 bits round to 1 bit.
    bit = proto.duty_resolution
    assert bit == pytest.approx(0.0005)
    frame = proto.decode(proto.encode_command([1.52 * bit, -1.52 * bit, 1.48 * bit,
                                               -1.48 * bit], 0))
    assert frame.duties == pytest.approx((2 * bit, -2 * bit, bit, -bit), abs=1e-12)


def test_three_jet_command_sends_zero_for_jet_3(proto):
    frame = proto.decode(proto.encode_command([0.2, 0.4, 0.6], 0))
    assert frame.duties == pytest.approx((0.2, 0.4, 0.6, 0.0), abs=1e-12)


@pytest.mark.parametrize('jet,speed,current,voltage', [
    (0, -32768.0, -327.68, 0.0),     # lower extremes
    (3, 32767.0, 327.67, 40.95),     # upper extremes
    (1, 1500.0, 2.35, 14.8),         # middle
])
def test_status_round_trip(proto, jet, speed, current, voltage):
    msg = proto.encode_status(jet, speed, current, voltage, Fault.NONE, counter=15)
    assert msg.arbitration_id == 0x110 + jet and msg.dlc == 8
    frame = proto.decode(msg)
    assert isinstance(frame, StatusFrame) and frame.jet == jet and frame.counter == 15
    assert frame.speed_rpm == pytest.approx(speed, abs=1e-9)
    assert frame.current_a == pytest.approx(current, abs=1e-9)
    assert frame.voltage_v == pytest.approx(voltage, abs=1e-9)
    assert frame.faults == Fault.NONE


@pytest.mark.parametrize('faults', [*FAULT_SIGNALS, Fault(63)])
def test_status_fault_bits_round_trip(proto, faults):
    assert proto.decode(proto.encode_status(2, 0, 0, 12, faults, 0)).faults == faults


def test_status_saturates_like_an_adc(proto):
    frame = proto.decode(proto.encode_status(0, 40000.0, -500.0, 60.0, Fault.NONE, 0))
    assert (frame.speed_rpm, frame.current_a, frame.voltage_v) == \
        pytest.approx((32767, -327.68, 40.95))


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_status_refuses_non_finite(proto, bad):
    with pytest.raises(ValueError, match='Speed of jet 1'):
        proto.encode_status(1, bad, 0.0, 12.0)


@pytest.mark.parametrize('sender,aid', [('MAIN_BOARD', 0x701), ('MOTOR_BOARD', 0x702)])
@pytest.mark.parametrize('state', list(NodeState))
def test_heartbeat_round_trip(proto, sender, aid, state):
    msg = proto.encode_heartbeat(sender, state, counter=15)
    assert msg.arbitration_id == aid and msg.dlc == 3
    frame = proto.decode(msg)
    assert frame == HeartbeatFrame(aid, sender, state, 15)


@pytest.mark.parametrize('duties,match', [
    ([math.nan, 0, 0, 0], 'jet 0 must be finite'),
    ([0, math.inf, 0, 0], 'jet 1 must be finite'),
    ([0, 0, -math.inf, 0], 'jet 2 must be finite'),
    ([0, 0, 0, 1.0005], r'jet 3 must be in \[-1, 1\], got 1.0005'),
    ([-1.2, 0, 0, 0], r'jet 0 must be in \[-1, 1\], got -1.2'),
    ([0, 0, 0, 0, 0], '1..4 entries'),
    ([], '1..4 entries'),
    (['fast', 0, 0], 'sequence of numbers'),
])
def test_bad_duty_raises(proto, duties, match):
    with pytest.raises(ValueError, match=match):
        proto.encode_command(duties, 0)


def test_duty_rounding_error_above_one_is_clamped(proto):
    frame = proto.decode(proto.encode_command([1.0 + 1e-12, -1.0 - 1e-12, 0, 0], 0))
    assert frame.duties[:2] == (1.0, -1.0)


@pytest.mark.parametrize('counter', [-1, 16, 1.0, True])
def test_bad_counter_value_raises(proto, counter):
    with pytest.raises(ValueError, match='counter'):
        proto.encode_command([0, 0, 0, 0], counter)


def _good(proto):
    return proto.encode_command([0.1, 0.2, 0.3, 0.4], 0)


def test_unknown_id(proto):
    msg = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
    with pytest.raises(UnknownIdError, match='0x123'):
        proto.decode(msg)


def test_extended_id_is_unknown(proto):
    msg = can.Message(arbitration_id=0x100, data=bytes(_good(proto).data), is_extended_id=True)
    with pytest.raises(UnknownIdError, match='extended'):
        proto.decode(msg)


def test_short_dlc(proto):
    good = _good(proto)
    msg = can.Message(arbitration_id=0x100, data=bytes(good.data)[:5], is_extended_id=False)
    with pytest.raises(LengthError, match=r'0x100 \(MOTOR_COMMAND\): DLC 5.*expected 8'):
        proto.decode(msg)


def test_bad_checksum_names_id_and_value(proto):
    data = bytearray(_good(proto).data)
    data[-1] ^= 0x01
    msg = can.Message(arbitration_id=0x100, data=data, is_extended_id=False)
    with pytest.raises(ChecksumError, match=f'0x100.*checksum 0x{data[-1]:02X}'):
        proto.decode(msg)


def test_single_bit_flip_anywhere_is_caught(proto):
    good = bytes(_good(proto).data)
    for bit in range(8 * 8):
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(ChecksumError):
            proto.decode(can.Message(arbitration_id=0x100, data=data, is_extended_id=False))


def test_frame_under_wrong_id_fails_checksum(proto):
    # A status frame of jet 0 delivered as jet 1: same layout, so only the id in the CRC tells.
    data = bytes(proto.encode_status(0, 100, 1, 12, Fault.NONE, 0).data)
    with pytest.raises(ChecksumError):
        proto.decode(can.Message(arbitration_id=0x111, data=data, is_extended_id=False))


def test_out_of_range_duty_on_the_wire(proto):
    # Raw 2047 (0x7FF) = 1.0235 fits the 12 bits but is outside the DBC's [-1, 1].
    payload = (0x7FF).to_bytes(7, 'little')
    data = payload + bytes([frame_checksum(0x100, payload)])
    with pytest.raises(SignalRangeError, match='jet 0 is 1.0235'):
        proto.decode(can.Message(arbitration_id=0x100, data=data, is_extended_id=False))


def test_error_and_remote_frames(proto):
    with pytest.raises(FrameTypeError):
        proto.decode(can.Message(arbitration_id=0x100, is_error_frame=True))
    with pytest.raises(FrameTypeError):
        proto.decode(can.Message(arbitration_id=0x100, is_remote_frame=True, dlc=8))


def test_frame_errors_are_can_operation_errors():
    assert issubclass(FrameError, can.CanOperationError)
    for cls in (UnknownIdError, LengthError, ChecksumError, CounterJumpError,
                CounterRepeatError, SignalRangeError, FrameTypeError):
        assert issubclass(cls, FrameError)


def test_counter_wraps_from_15_to_0(proto):
    check = CounterCheck()
    for counter in [13, 14, 15, 0, 1]:
        proto.decode(proto.encode_command([0, 0, 0, 0], counter), check)


def test_counter_jump_and_repeat(proto):
    check = CounterCheck()
    proto.decode(proto.encode_command([0, 0, 0, 0], 3), check)
    with pytest.raises(CounterJumpError, match='0x100.*jumped to 6, expected 4') as e:
        proto.decode(proto.encode_command([0, 0, 0, 0], 6), check)
    assert (e.value.counter, e.value.expected) == (6, 4)
    # Resynchronised on 6: 7 is accepted, a repeated 7 is not.
    proto.decode(proto.encode_command([0, 0, 0, 0], 7), check)
    with pytest.raises(CounterRepeatError, match='counter 7 repeated'):
        proto.decode(proto.encode_command([0, 0, 0, 0], 7), check)


def test_counters_are_per_id(proto):
    check = CounterCheck()
    proto.decode(proto.encode_command([0, 0, 0, 0], 3), check)
    proto.decode(proto.encode_status(0, 0, 0, 12, Fault.NONE, 9), check)
    proto.decode(proto.encode_command([0, 0, 0, 0], 4), check)
    proto.decode(proto.encode_status(0, 0, 0, 12, Fault.NONE, 10), check)


def test_bad_dbc_path_names_the_file(tmp_path):
    missing = tmp_path / 'nope.dbc'
    with pytest.raises(ValueError, match='nope.dbc'):
        Protocol(str(missing))


def test_dbc_without_checksum_in_last_byte_is_refused(tmp_path):
    text = Path(config_path('lancelet_motor.dbc')).read_text()
    bad = text.replace(' SG_ Checksum : 16|8@1+ (1,0) [0|255] "" MOTOR_BOARD',
                       ' SG_ Checksum : 12|8@1+ (1,0) [0|255] "" MOTOR_BOARD', 1)
    assert bad != text
    path = tmp_path / 'bad.dbc'
    path.write_text(bad)
    with pytest.raises(ValueError, match='MAIN_HEARTBEAT.Checksum'):
        Protocol(str(path))


def test_frame_checksum_through_the_id_table_is_the_crc_of_id_and_payload():
    from lancelet_ros.canbus.protocol import crc8_sae_j1850, frame_checksum
    rng = random.Random(0)
    for aid in range(0x800):
        payload = rng.randbytes(rng.randrange(8))
        assert frame_checksum(aid, payload) == crc8_sae_j1850(
            bytes(((aid >> 8) & 0x07, aid & 0xFF)) + payload)


def test_frames_copy_like_messages():
    # the protocol's frames (CanFrame) deep-copy as python-can's Message does (its virtual bus
    # copies each frame for every receiver): equal fields, data of its own
    import copy

    import can

    from lancelet_ros.canbus.protocol import CanFrame
    f = CanFrame(arbitration_id=0x101, is_extended_id=False, data=bytearray(b'\x01\x02\x03'),
                 dlc=3, channel='vc', timestamp=1.5)
    c, ref = copy.deepcopy(f), copy.deepcopy(can.Message(
        arbitration_id=0x101, is_extended_id=False, data=bytearray(b'\x01\x02\x03'), dlc=3,
        channel='vc', timestamp=1.5))
    assert type(c) is CanFrame and c.equals(ref) and c.channel == 'vc'
    c.data[0] = 9
    assert f.data[0] == 1
    a = can.Bus(interface='virtual', channel='copy-test')
    b = can.Bus(interface='virtual', channel='copy-test')
    try:
        a.send(f)
        got = b.recv(1.0)
        assert got.arbitration_id == 0x101 and bytes(got.data) == b'\x01\x02\x03'
    finally:
        a.shutdown()
        b.shutdown()
