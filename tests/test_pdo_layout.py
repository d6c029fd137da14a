"""The one PDO layout (decoder.can.frames.PDO_LAYOUTS) is what the shipped EDS and DBC say."""

from __future__ import annotations

import canopen
import cantools
import pytest

from decoder.can import frames
from decoder.can.drive_od import DEFAULT_EDS

NODE = 5
DATA_TYPES = {
    (8, False): canopen.objectdictionary.UNSIGNED8,
    (8, True): canopen.objectdictionary.INTEGER8,
    (16, False): canopen.objectdictionary.UNSIGNED16,
    (16, True): canopen.objectdictionary.INTEGER16,
    (32, False): canopen.objectdictionary.UNSIGNED32,
    (32, True): canopen.objectdictionary.INTEGER32,
}


@pytest.mark.parametrize("layout", frames.PDO_LAYOUTS, ids=lambda layout: layout.name)
def test_the_shipped_eds_maps_each_pdo_as_its_layout_says(layout: frames.PdoLayout) -> None:
    od = canopen.objectdictionary.import_od(str(DEFAULT_EDS), NODE)
    assert od[layout.communication][1].default == layout.cob_base + NODE
    assert od[layout.communication][2].default == layout.transmission_type
    assert od[layout.mapping][0].default == len(layout.objects)
    for sub, obj in enumerate(layout.objects, start=1):
        assert od[layout.mapping][sub].default == obj.entry, f"{layout.name} entry {sub}"
        var = od.get_variable(obj.index, obj.subindex)
        assert var is not None and var.pdo_mappable, f"0x{obj.index:04X} {obj.name}"
        assert var.data_type == DATA_TYPES[obj.bits, obj.signed], f"0x{obj.index:04X} {obj.name}"


@pytest.mark.parametrize("layout", frames.PDO_LAYOUTS, ids=lambda layout: layout.name)
def test_the_shipped_dbc_places_each_pdo_signal_as_its_layout_says(
    layout: frames.PdoLayout,
) -> None:
    db = cantools.database.load_file(frames.DBC_PATH)
    for node in (1, 32):
        message = db.get_message_by_frame_id(layout.cob_base + node)
        assert message.name == f"{layout.name}_{node}"
        assert message.length == frames.PDO1_STRUCT.size == sum(o.bits for o in layout.objects) // 8
        signals = sorted(message.signals, key=lambda s: s.start)
        for obj, start in zip(layout.objects, layout.offsets, strict=True):
            inside = [s for s in signals if start <= s.start < start + obj.bits]
            assert inside, f"{message.name}: no signal for {obj.name}"
            assert all(s.start + s.length <= start + obj.bits for s in inside), obj.name
            if len(inside) == 1:  # a whole object (the statusword is split into its bits)
                (signal,) = inside
                assert (signal.start, signal.length, signal.is_signed) == (
                    start, obj.bits, obj.signed), f"{message.name}.{signal.name}"


def test_both_pdo1s_share_the_one_payload_struct() -> None:
    for layout in frames.PDO_LAYOUTS:
        assert layout.format == frames.PDO1_STRUCT.format
        assert layout.entries == tuple(
            o.index << 16 | o.subindex << 8 | o.bits for o in layout.objects)
    assert frames.RPDO1_MAPPING == frames.RPDO1_LAYOUT.entries == (0x60400010, 0x607A0020)
    assert frames.TPDO1_MAPPING == frames.TPDO1_LAYOUT.entries == (0x60410010, 0x60640020)
    word, position = 0xBEEF, -123_456
    payload = frames.pack_pdo1(word, position)
    assert payload == frames.PDO1_STRUCT.pack(word, position)
    assert frames.decode_pdo1(payload) == (word, position)
