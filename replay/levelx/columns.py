"""The columns of the inD-family CSV files (inD, rounD, exiD, uniD; docs/datasets.md, inD, rounD, exiD and uniD):
name, kind and whether a file may lack it, and the sentinels of exiD's surrounding-vehicle columns."""

from __future__ import annotations

from ..tables import Column

__all__ = ["EXID_COLUMNS", "EXID_ID_COLUMNS", "EXID_LIST_COLUMNS", "EXID_OPTIONAL", "LEVELX_DATASETS", "META_CORE",
           "META_DERIVED", "META_OPTIONAL", "META_REQUIRED", "NO_LEAD_DV", "NO_VEHICLE", "TRACKS_COMMON",
           "TRACKS_META_COLUMNS", "VRU_CLASSES"]

#: The inD-family datasets.
LEVELX_DATASETS = ("ind", "round", "exid", "unid")
#: Classes without a box (length = width = 0).
VRU_CLASSES = frozenset({"pedestrian", "bicycle", "motorcycle", "animal"})
#: exiD sentinels: no vehicle (ids, DHW, THW, TTC) and no lead (leadDV).
NO_VEHICLE = -1
NO_LEAD_DV = -1000.0

#: recordingMeta columns the Recording needs.
META_REQUIRED = [Column("recordingId", "int"), Column("locationId", "int"), Column("frameRate", "float"),
                 Column("speedLimit", "float"), Column("xUtmOrigin", "float"), Column("yUtmOrigin", "float")]
#: Other known recordingMeta columns (typed when present); any further column is kept as text.
META_OPTIONAL = [Column("weekday", "str", True), Column("startTime", "float", True), Column("duration", "float", True),
                 Column("numTracks", "int", True), Column("numVehicles", "int", True), Column("numVRUs", "int", True),
                 Column("numVrus", "int", True), Column("latLocation", "float", True),
                 Column("lonLocation", "float", True), Column("orthoPxToMeter", "float", True),
                 Column("exportVersion", "str", True)]
META_CORE = {c.name for c in META_REQUIRED}
META_DERIVED = {"duration", "numTracks", "numVehicles", "numVRUs", "numVrus"}
#: tracksMeta columns (every one required).
TRACKS_META_COLUMNS = [Column("recordingId", "int"), Column("trackId", "int"), Column("initialFrame", "int"),
                       Column("finalFrame", "int"), Column("numFrames", "int"), Column("width", "float"),
                       Column("length", "float"), Column("class", "str")]
#: tracks.csv columns of every inD-family dataset.
TRACKS_COMMON = [Column("recordingId", "int"), Column("trackId", "int"), Column("frame", "int"),
                 Column("trackLifetime", "int")] + [Column(name, "float") for name in (
                     "xCenter", "yCenter", "heading", "width", "length", "xVelocity", "yVelocity", "xAcceleration",
                     "yAcceleration", "lonVelocity", "latVelocity", "lonAcceleration", "latAcceleration")]
#: exiD list columns (``;``-separated, one entry per lanelet containing the centre) and their element kind.
EXID_LIST_COLUMNS = {"latLaneCenterOffset": "float", "laneWidth": "float", "laneletId": "int",
                     "lonLaneletPos": "float", "laneletLength": "float", "leftAlongsideId": "int",
                     "rightAlongsideId": "int"}
#: exiD surrounding-vehicle id columns (NO_VEHICLE where there is none).
EXID_ID_COLUMNS = ("leadId", "rearId", "leftLeadId", "leftRearId", "rightLeadId", "rightRearId")
#: The further tracks.csv columns of exiD, in file order.
EXID_COLUMNS = ([Column("traveledDistance", "float"), Column("latLaneCenterOffset", "str"),
                 Column("laneWidth", "str"), Column("laneletId", "str"), Column("laneChange", "int"),
                 Column("lonLaneletPos", "str"), Column("laneletLength", "str")]
                + [Column(name, "float") for name in ("leadDHW", "leadTHW", "leadTTC", "leadDV")]
                + [Column("leadId", "int"), Column("rearId", "int"), Column("leftLeadId", "int"),
                   Column("leftRearId", "int"), Column("leftAlongsideId", "str"), Column("rightLeadId", "int"),
                   Column("rightRearId", "int"), Column("rightAlongsideId", "str")])
#: OpenDRIVE references of exiD v2 files: read as text when present, never written (SimCARS has no OpenDRIVE map).
EXID_OPTIONAL = [Column("odrRoadId", "str", True), Column("odrSectionNo", "str", True),
                 Column("odrLaneId", "str", True)]
