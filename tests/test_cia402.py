"""CiA 402 power state machine: every command in every state, every statusword."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from decoder.can.cia402 import (
    CW_DISABLE_OPERATION,
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DISABLED_STATES,
    Cia402State,
    Command,
    PowerStateMachine,
    Statusword,
    decode_controlword,
    decode_statusword,
    encode_statusword,
    next_state,
    state_from_statusword,
)

S = Cia402State
C = Command

# The transition table of CiA 402 (IEC 61800-7-201, figure "state machine"), written
# out here independently of the implementation: (number, from, command, to).
SPEC_TRANSITIONS = [
    (2, S.SWITCH_ON_DISABLED, C.SHUTDOWN, S.READY_TO_SWITCH_ON),
    (3, S.READY_TO_SWITCH_ON, C.SWITCH_ON, S.SWITCHED_ON),
    (34, S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION, S.OPERATION_ENABLED),  # 3 + 4
    (4, S.SWITCHED_ON, C.ENABLE_OPERATION, S.OPERATION_ENABLED),
    (5, S.OPERATION_ENABLED, C.SWITCH_ON, S.SWITCHED_ON),  # disable operation
    (6, S.SWITCHED_ON, C.SHUTDOWN, S.READY_TO_SWITCH_ON),
    (7, S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),
    (7, S.READY_TO_SWITCH_ON, C.QUICK_STOP, S.SWITCH_ON_DISABLED),
    (8, S.OPERATION_ENABLED, C.SHUTDOWN, S.READY_TO_SWITCH_ON),
    (9, S.OPERATION_ENABLED, C.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),
    (10, S.SWITCHED_ON, C.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),
    (10, S.SWITCHED_ON, C.QUICK_STOP, S.SWITCH_ON_DISABLED),
    (11, S.OPERATION_ENABLED, C.QUICK_STOP, S.QUICK_STOP_ACTIVE),
    (12, S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED),
    (16, S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION, S.OPERATION_ENABLED),
]

CANONICAL = {
    C.SHUTDOWN: CW_SHUTDOWN,
    C.SWITCH_ON: CW_SWITCH_ON,
    C.ENABLE_OPERATION: CW_ENABLE_OPERATION,
    C.DISABLE_VOLTAGE: CW_DISABLE_VOLTAGE,
    C.QUICK_STOP: CW_QUICK_STOP,
    C.FAULT_RESET: CW_FAULT_RESET,
}

# Statusword patterns of CiA 402, as printed (x = don't care), bit 15 first.
SPEC_STATUS_PATTERNS = {
    S.NOT_READY_TO_SWITCH_ON: "xxxxxxxxx0xx0000",
    S.SWITCH_ON_DISABLED: "xxxxxxxxx1xx0000",
    S.READY_TO_SWITCH_ON: "xxxxxxxxx01x0001",
    S.SWITCHED_ON: "xxxxxxxxx01x0011",
    S.OPERATION_ENABLED: "xxxxxxxxx01x0111",
    S.QUICK_STOP_ACTIVE: "xxxxxxxxx00x0111",
    S.FAULT_REACTION_ACTIVE: "xxxxxxxxx0xx1111",
    S.FAULT: "xxxxxxxxx0xx1000",
}


def matches(word: int, pattern: str) -> bool:
    bits = format(word, "016b")
    return all(p == "x" or p == b for p, b in zip(pattern, bits, strict=True))


def machine_in(state: Cia402State) -> PowerStateMachine:
    """A machine driven into `state` by legal means only."""
    m = PowerStateMachine()
    if state is S.NOT_READY_TO_SWITCH_ON:
        return m
    m.init_complete()
    path = {
        S.SWITCH_ON_DISABLED: [],
        S.READY_TO_SWITCH_ON: [CW_SHUTDOWN],
        S.SWITCHED_ON: [CW_SHUTDOWN, CW_SWITCH_ON],
        S.OPERATION_ENABLED: [CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION],
        S.QUICK_STOP_ACTIVE: [CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION, CW_QUICK_STOP],
    }
    if state in (S.FAULT_REACTION_ACTIVE, S.FAULT):
        m.fault()
        if state is S.FAULT:
            m.fault_reaction_complete()
    else:
        for word in path[state]:
            m.apply_controlword(word)
    assert m.state is state
    return m


def test_machine_starts_not_ready_and_init_makes_it_switch_on_disabled() -> None:
    m = PowerStateMachine()
    assert m.state is S.NOT_READY_TO_SWITCH_ON
    for word in CANONICAL.values():  # no command acts before initialisation
        m.apply_controlword(word)
        assert m.state is S.NOT_READY_TO_SWITCH_ON
    m.init_complete()
    assert m.state is S.SWITCH_ON_DISABLED
    m.init_complete()
    assert m.state is S.SWITCH_ON_DISABLED


@pytest.mark.parametrize("state", list(S))
@pytest.mark.parametrize("command", [c for c in C if c is not C.FAULT_RESET])
def test_every_command_in_every_state_follows_the_spec_table(
    state: Cia402State, command: Command
) -> None:
    expected = {(f, c): t for _, f, c, t in SPEC_TRANSITIONS}.get((state, command), state)
    assert next_state(state, command) is expected
    m = machine_in(state)
    assert m.apply_controlword(CANONICAL[command]) is expected
    assert m.state is expected


@pytest.mark.parametrize("state", list(S))
def test_fault_reset_acts_only_in_fault_and_only_on_a_rising_edge(state: Cia402State) -> None:
    m = machine_in(state)
    m.apply_controlword(CW_DISABLE_VOLTAGE)  # bit 7 low, so the next word is an edge
    before = m.state
    m.apply_controlword(CW_FAULT_RESET)
    if state is S.FAULT:
        assert m.state is S.SWITCH_ON_DISABLED  # 15
    else:
        assert m.state is before


def test_fault_reset_held_high_does_not_reset_a_new_fault() -> None:
    m = machine_in(S.FAULT)
    m.apply_controlword(CW_FAULT_RESET)  # previous word was 0: rising edge
    assert m.state is S.SWITCH_ON_DISABLED
    m.fault()
    m.fault_reaction_complete()
    m.apply_controlword(CW_FAULT_RESET)  # still high: no edge
    assert m.state is S.FAULT
    m.apply_controlword(CW_DISABLE_VOLTAGE)
    m.apply_controlword(CW_FAULT_RESET | CW_ENABLE_OPERATION)  # edge, other bits ignored
    assert m.state is S.SWITCH_ON_DISABLED


def test_fault_reset_edge_counts_from_the_fresh_machine() -> None:
    m = PowerStateMachine()
    m.init_complete()
    m.fault()
    m.fault_reaction_complete()
    m.apply_controlword(CW_FAULT_RESET)  # initial previous word is 0
    assert m.state is S.SWITCH_ON_DISABLED


@pytest.mark.parametrize("state", list(S))
def test_a_fault_in_any_state_leads_through_fault_reaction_to_fault(state: Cia402State) -> None:
    m = machine_in(state)
    m.fault()  # 13
    assert m.state in (S.FAULT_REACTION_ACTIVE, S.FAULT)
    if state is not S.FAULT:
        assert m.state is S.FAULT_REACTION_ACTIVE
    for word in (CW_SHUTDOWN, CW_ENABLE_OPERATION, CW_FAULT_RESET):  # reaction ignores all
        if m.state is S.FAULT_REACTION_ACTIVE:
            m.apply_controlword(word)
            assert m.state is S.FAULT_REACTION_ACTIVE
    m.fault_reaction_complete()  # 14
    assert m.state is S.FAULT


def test_fault_state_ignores_every_command_but_fault_reset() -> None:
    m = machine_in(S.FAULT)
    for word in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION, CW_QUICK_STOP, 0):
        assert m.apply_controlword(word) is S.FAULT


@pytest.mark.parametrize("state", list(S))
def test_internal_events_act_only_in_their_state(state: Cia402State) -> None:
    m = machine_in(state)
    m.quick_stop_complete()
    assert m.state is (S.SWITCH_ON_DISABLED if state is S.QUICK_STOP_ACTIVE else state)
    m = machine_in(state)
    m.fault_reaction_complete()
    assert m.state is (S.FAULT if state is S.FAULT_REACTION_ACTIVE else state)
    m = machine_in(state)
    m.init_complete()
    assert m.state is (S.SWITCH_ON_DISABLED if state is S.NOT_READY_TO_SWITCH_ON else state)


def test_reset_returns_to_not_ready_and_forgets_the_last_controlword() -> None:
    m = machine_in(S.FAULT)
    m.apply_controlword(CW_FAULT_RESET)
    m.reset()
    assert m.state is S.NOT_READY_TO_SWITCH_ON
    m.init_complete()
    m.fault()
    m.fault_reaction_complete()
    m.apply_controlword(CW_FAULT_RESET)  # an edge again after the reset
    assert m.state is S.SWITCH_ON_DISABLED


def test_the_enable_sequence_and_disable_operation() -> None:
    m = machine_in(S.SWITCH_ON_DISABLED)
    assert m.apply_controlword(CW_SHUTDOWN) is S.READY_TO_SWITCH_ON
    assert m.apply_controlword(CW_SWITCH_ON) is S.SWITCHED_ON
    assert m.apply_controlword(CW_ENABLE_OPERATION) is S.OPERATION_ENABLED
    assert m.apply_controlword(CW_DISABLE_OPERATION) is S.SWITCHED_ON
    assert m.apply_controlword(CW_ENABLE_OPERATION) is S.OPERATION_ENABLED
    assert m.apply_controlword(CW_DISABLE_VOLTAGE) is S.SWITCH_ON_DISABLED


def spec_command(word: int) -> Command:
    """Controlword decoding by the printed patterns (bits 7 3 2 1 0, x = don't care)."""
    bits = format(word & 0x8F, "08b")
    b7, b3, b2, b1, b0 = bits[0], bits[4], bits[5], bits[6], bits[7]
    if b7 == "1":
        return C.FAULT_RESET
    if b1 == "0":
        return C.DISABLE_VOLTAGE
    if (b2, b1) == ("0", "1"):
        return C.QUICK_STOP
    if (b2, b1, b0) == ("1", "1", "0"):
        return C.SHUTDOWN
    if (b3, b2, b1, b0) == ("0", "1", "1", "1"):
        return C.SWITCH_ON
    assert (b3, b2, b1, b0) == ("1", "1", "1", "1")
    return C.ENABLE_OPERATION


def test_every_controlword_decodes_as_the_spec_patterns_say() -> None:
    for word in range(0x10000):
        assert decode_controlword(word) is spec_command(word), hex(word)


def test_canonical_controlwords_decode_to_their_commands() -> None:
    for command, word in CANONICAL.items():
        assert decode_controlword(word) is command


@pytest.mark.parametrize("bad", [-1, 0x10000])
def test_controlword_outside_16_bits_is_rejected(bad: int) -> None:
    with pytest.raises(ValueError, match="controlword"):
        decode_controlword(bad)


@pytest.mark.slow
def test_every_statusword_decodes_to_the_state_whose_pattern_it_matches() -> None:
    for word in range(0x10000):
        matched = [s for s, p in SPEC_STATUS_PATTERNS.items() if matches(word, p)]
        assert len(matched) <= 1
        assert state_from_statusword(word) is (matched[0] if matched else None), hex(word)
        if matched:
            assert decode_statusword(word).state is matched[0]
        else:
            with pytest.raises(ValueError, match=f"0x{word:04X}"):
                decode_statusword(word)


FLAGS = (
    "voltage_enabled",
    "warning",
    "remote",
    "target_reached",
    "internal_limit",
    "follows_command",
    "following_error",
)


@pytest.mark.parametrize("state", list(S))
def test_statusword_round_trips_for_every_state_and_flag_combination(state: Cia402State) -> None:
    for values in itertools.product([False, True], repeat=len(FLAGS)):
        status = Statusword(state, **dict(zip(FLAGS, values, strict=True)))
        word = encode_statusword(status)
        assert matches(word, SPEC_STATUS_PATTERNS[state])
        assert decode_statusword(word) == status


def test_statusword_flag_bits_are_where_cia402_puts_them() -> None:
    base = encode_statusword(Statusword(S.OPERATION_ENABLED))
    assert base == 0x0027
    for flag, bit in zip(FLAGS, (4, 7, 9, 10, 11, 12, 13), strict=True):
        word = encode_statusword(Statusword(S.OPERATION_ENABLED, **{flag: True}))
        assert word == base | 1 << bit, flag


@pytest.mark.parametrize("bad", [-1, 0x10000])
def test_statusword_outside_16_bits_is_rejected(bad: int) -> None:
    with pytest.raises(ValueError, match="statusword"):
        decode_statusword(bad)


@given(st.lists(st.integers(0, 0xFFFF), max_size=40), st.sampled_from(list(S)))
def test_disable_voltage_always_ends_in_a_disabled_state(
    words: list[int], start: Cia402State
) -> None:
    m = machine_in(start)
    for word in words:
        m.apply_controlword(word)
        assert m.state in S
    m.apply_controlword(CW_DISABLE_VOLTAGE)
    if m.state is S.FAULT_REACTION_ACTIVE:
        m.fault_reaction_complete()
    assert m.state in DISABLED_STATES


@given(st.lists(st.integers(0, 0xFFFF), max_size=40))
def test_operation_enabled_is_reached_only_through_switched_on_or_ready(words: list[int]) -> None:
    m = machine_in(S.SWITCH_ON_DISABLED)
    for word in words:
        before = m.state
        after = m.apply_controlword(word)
        if after is S.OPERATION_ENABLED and before is not S.OPERATION_ENABLED:
            assert before in (S.SWITCHED_ON, S.READY_TO_SWITCH_ON, S.QUICK_STOP_ACTIVE)
            assert decode_controlword(word) is C.ENABLE_OPERATION
