"""Sensors: presets, JSON sensor files with units, one clear line for each bad field."""

import json

import pytest

from tactbench.contact import ContactConfig
from tactbench.errors import TactbenchError
from tactbench.pipeline import sensor_contact
from tactbench.sensor.presets import SENSORS, get_sensor, load_sensor_file, sensor_from_dict


def _write(tmp_path, data, name="s.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_sensor_file_with_units(tmp_path):
    path = _write(tmp_path, {"name": "sq", "rows": 320, "cols": 320, "pixel_size": "0.06mm",
                             "camera_offset": 0.025, "gel": "dome", "dome_height": "1.2mm"})
    spec = get_sensor(str(path))
    assert (spec.rows, spec.cols, spec.name) == (320, 320, "sq")
    assert spec.pixel_size == pytest.approx(6e-5) and spec.dome_height == pytest.approx(1.2e-3)
    assert spec.focal == pytest.approx(0.025 / 6e-5)
    assert sensor_from_dict(spec.to_dict()) == spec  # a stored description reads back
    assert get_sensor("gelsight-mini") is SENSORS["gelsight-mini"]
    assert get_sensor(spec) is spec


def test_domed_sensor_presses_with_its_dome(tmp_path):
    flat = ContactConfig()
    dome = get_sensor(str(_write(tmp_path, {"name": "d", "rows": 240, "cols": 320,
                                            "pixel_size": 6e-5, "gel": "dome",
                                            "dome_height": "1mm"})))
    assert sensor_contact(flat, get_sensor("gelsight-mini")) is flat
    pressed = sensor_contact(flat, dome)
    assert pressed.dome and pressed.dome_height == pytest.approx(1e-3)


@pytest.mark.parametrize("data,message", [
    ({"rows": 240, "cols": 320, "pixel_size": "0.06mm"}, "lacks name"),
    ({"name": "x", "rows": 240, "pixel_size": "0.06mm"}, "lacks cols"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": -6e-5}, "positive length"),
    ({"name": "x", "rows": -240, "cols": 320, "pixel_size": 6e-5}, "rows must be a whole"),
    ({"name": "x", "rows": 240.5, "cols": 320, "pixel_size": 6e-5}, "rows must be a whole"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": "0.06"}, "has no unit"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": 60}, "outside 1 um-1 mm"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": 6e-5, "gel": "cone"}, "gel 'cone'"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": 6e-5, "pixels": 3}, "unknown field"),
    ({"name": "a b", "rows": 240, "cols": 320, "pixel_size": 6e-5}, "name 'a b'"),
    ({"name": "x", "rows": 240, "cols": 320, "pixel_size": 6e-5, "gel": "dome",
      "dome_height": "9mm"}, "too high"),
    ([1, 2], "JSON object"),
])
def test_bad_sensor_file_is_one_line(tmp_path, data, message):
    with pytest.raises(TactbenchError, match=message) as err:
        get_sensor(str(_write(tmp_path, data)))
    assert "\n" not in str(err.value) and "s.json" in str(err.value)


def test_unreadable_sensor_files(tmp_path):
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(TactbenchError, match="not readable JSON"):
        load_sensor_file(tmp_path / "bad.json")
    with pytest.raises(TactbenchError, match="does not exist"):
        get_sensor(str(tmp_path / "missing.json"))
    with pytest.raises(TactbenchError, match="unknown sensor 'gelsight'"):
        get_sensor("gelsight")
