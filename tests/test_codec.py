"""Canonical envelope encoding: same value, same bytes; garbage is refused with CodecError."""
import numpy as np
import pytest

from bus.codec import CodecError, Envelope, decode_value, encode_value


def test_map_order_does_not_change_the_bytes():
    assert encode_value({"b": 1, "a": [1.5, "x"]}) == encode_value({"a": [1.5, "x"], "b": 1})


def test_numbers_are_canonical_across_python_and_numpy_types():
    assert encode_value(np.float64(0.1)) == encode_value(0.1)
    assert encode_value(np.int32(7)) == encode_value(7)
    assert encode_value((1, 2)) == encode_value([1, 2])


def test_arrays_round_trip_with_dtype_and_shape():
    array = np.arange(12, dtype=np.float64).reshape(3, 4) / 7
    back = decode_value(encode_value({"a": array}))["a"]
    assert back.dtype == np.float64 and back.shape == (3, 4)
    assert np.array_equal(back, array)
    big_endian = array.astype(">f8")
    assert encode_value(big_endian) == encode_value(array)


def test_envelope_round_trip():
    env = Envelope(3, "world", 4, {"ranges_m": np.ones(16)})
    again = Envelope.decode(env.encode())
    assert (again.tick, again.owner, again.seq) == (3, "world", 4)
    assert np.array_equal(again.v["ranges_m"], np.ones(16))


@pytest.mark.parametrize("payload", [b"", b"\xff\xfe", encode_value([1, 2]), encode_value({"tick": 1}),
                                     encode_value({"tick": -1, "owner": "a", "seq": 1, "v": 0}),
                                     encode_value({"tick": 1, "owner": 5, "seq": 1, "v": 0}),
                                     encode_value({"tick": 1, "owner": "a", "seq": 0, "v": 0})])
def test_malformed_envelopes_raise_codec_error(payload):
    with pytest.raises(CodecError):
        Envelope.decode(payload)


def test_values_without_canonical_form_are_refused():
    with pytest.raises(CodecError, match="set"):
        encode_value({"s": {1, 2}})
    with pytest.raises(CodecError, match="map key"):
        encode_value({1: "x"})
    with pytest.raises(CodecError, match="dtype"):
        encode_value(np.array(["a"]))


def test_peeking_an_envelope_reads_its_header_and_checks_the_rest():
    from bus.codec import peek_envelope
    payload = Envelope(7, "world", 3, {"ranges_m": np.ones(4)}).encode()
    assert peek_envelope(payload) == (7, "world", 3)
    for bad in (payload[:-3], payload + b"\x00", encode_value({"tick": 1}), b"\xc1"):
        with pytest.raises(CodecError):
            peek_envelope(bad)


def test_nested_values_keep_the_bytes_of_the_reference_encoding():
    """Exact bytes, recorded from the general (isinstance) encoder before the fast path for built-in
    containers existed: nested maps out of order, tuples, numpy scalars and arrays, a dict subclass."""
    import collections
    value = {"z": [1, 2.5, "s", None, True, b"\x00"],
             "a": ({"y": np.float64(0.1), "x": np.int32(-3)}, [np.arange(3, dtype=np.int16)]),
             "m": collections.OrderedDict([("q", 1), ("b", (2, 3))]), "n": {"k": {"j": [[], {}]}}, "f": np.bool_(True)}
    assert encode_value(value).hex() == (
        "85a1619282a178fda179cb3fb999999999999a91c70d0192a33c69329103000001000200a166c3a16d82a162920203a17101"
        "a16e81a16b81a16a929080a17a9601cb4004000000000000a173c0c3c40100")
