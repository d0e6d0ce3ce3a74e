"""Latency measurement over synthetic histories (no simulator needed)."""

from mamr_host.pil import PinEvent, UartByte, frame_end_to_pin_latency


def rx(*pairs):
    return [UartByte(c, v) for c, v in pairs]


def pin(cycle, name, level):
    return PinEvent(cycle, name[0], int(name[1:]), level)


def test_first_watched_change_after_each_end_byte():
    frames = rx((100, 0x41), (740, 0x00), (1380, 0x42), (2020, 0x00), (5000, 0x00))
    pins = [pin(50, "D7", 1), pin(760, "B5", 1), pin(800, "D7", 0), pin(900, "D8", 1),
            pin(2500, "D8", 0)]
    lat = frame_end_to_pin_latency(frames, pins, watch=["d7", "D8"])
    assert [(x.end_cycle, x.cycles) for x in lat] == [(740, 60), (2020, 480), (5000, None)]
    assert lat[0].pin_event == pin(800, "D7", 0)


def test_a_change_after_the_next_frame_belongs_to_that_frame():
    frames = rx((100, 0x00), (200, 0x00))
    lat = frame_end_to_pin_latency(frames, [pin(250, "D7", 1)])
    assert [x.cycles for x in lat] == [None, 50]


def test_other_end_byte_and_all_pins():
    frames = rx((10, 0x7E), (20, 0x00))
    lat = frame_end_to_pin_latency(frames, [pin(10, "C0", 0)], end_byte=0x7E)
    assert [x.cycles for x in lat] == [0]


def test_call_stats():
    import pytest
    from mamr_host.pil import FunctionCall, call_stats
    calls = [FunctionCall(0, "step", 100), FunctionCall(10, "other", 5),
             FunctionCall(20, "step", 300)]
    st = call_stats(calls, "step")
    assert (st.count, st.mean, st.min, st.max) == (2, 200.0, 100, 300)
    with pytest.raises(ValueError, match="no completed call of nope"):
        call_stats(calls, "nope")
