"""Importers: detector archive files (GWF, HDF5, CSV, NPZ) into the contract's layout.

GWF files are read with gwpy (LALFrame backend), HDF5 files of gwpy's and LIGO's layouts
with h5py, each imported only when such a file is read; the optional ``frames`` extra
installs them.
"""

from ._archive import ImportResult, import_archive
from ._channels import (
    DEFAULT_PATTERN,
    channel_map_from_pattern,
    check_channel_map,
    parse_channel_map,
    read_channel_map,
)
from ._frames import gps_utc_offset_ns
from ._sources import CSV_TIME, FORMATS

__all__ = [
    "CSV_TIME",
    "DEFAULT_PATTERN",
    "FORMATS",
    "ImportResult",
    "channel_map_from_pattern",
    "check_channel_map",
    "gps_utc_offset_ns",
    "import_archive",
    "parse_channel_map",
    "read_channel_map",
]
