"""HDF5 touch datasets of ``tactbench generate``: schema v1, records, crash-safe writer, reader.

See docs/dataset.md for the file layout, units and frames.
"""

from tactbench.dataset.reader import Dataset, open_dataset
from tactbench.dataset.records import ObjectRecord, TouchSet
from tactbench.dataset.schema import (
    APPROACH_CLEARANCE,
    FORMAT_NAME,
    MESH_FIELDS,
    SCHEMA_VERSION,
    TOUCH_FIELDS,
    FieldSpec,
)
from tactbench.dataset.sensors import sensor_description
from tactbench.dataset.splits import press_objects
from tactbench.dataset.writer import DatasetWriter, ordered_ids, write_part

__all__ = [
    "APPROACH_CLEARANCE",
    "FORMAT_NAME",
    "MESH_FIELDS",
    "SCHEMA_VERSION",
    "TOUCH_FIELDS",
    "Dataset",
    "DatasetWriter",
    "FieldSpec",
    "ObjectRecord",
    "TouchSet",
    "open_dataset",
    "ordered_ids",
    "press_objects",
    "sensor_description",
    "write_part",
]
