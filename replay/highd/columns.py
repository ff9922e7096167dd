"""The columns of highD's three CSV files (docs/datasets.md, highD): name, kind and whether a file may lack it.

Only the columns SimCARS needs to build a Recording are required; every other column is optional (trimmed scenes
and hand-made files often omit them) and, when present, validated like the required ones.
"""

from __future__ import annotations

from ..tables import Column

__all__ = ["ALONGSIDE_ALIAS", "NEIGHBOUR_COLUMNS", "RECORDING_META_COLUMNS", "TRACKS_COLUMNS",
           "TRACKS_META_COLUMNS"]

#: The misspelling of ``rightAlongsideId`` in the official format description, accepted as an alias.
ALONGSIDE_ALIAS = ("rightAlsongsideId", "rightAlongsideId")

RECORDING_META_COLUMNS = (
    Column("id", "int"), Column("frameRate", "float"), Column("locationId", "int", True),
    Column("speedLimit", "float", True), Column("month", "str", True), Column("weekDay", "str", True),
    Column("startTime", "str", True), Column("duration", "float", True),
    Column("totalDrivenDistance", "float", True), Column("totalDrivenTime", "float", True),
    Column("numVehicles", "int", True), Column("numCars", "int", True), Column("numTrucks", "int", True),
    Column("upperLaneMarkings", "str"), Column("lowerLaneMarkings", "str"),
)
TRACKS_META_COLUMNS = (
    Column("id", "int"), Column("width", "float"), Column("height", "float"), Column("initialFrame", "int"),
    Column("finalFrame", "int"), Column("numFrames", "int"), Column("class", "str"),
    Column("drivingDirection", "int"), Column("traveledDistance", "float", True),
    Column("minXVelocity", "float", True), Column("maxXVelocity", "float", True),
    Column("meanXVelocity", "float", True), Column("minDHW", "float", True), Column("minTHW", "float", True),
    Column("minTTC", "float", True), Column("numLaneChanges", "int", True),
)
#: The eight neighbour-id columns of tracks.csv (0 = no vehicle).
NEIGHBOUR_COLUMNS = ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                     "rightPrecedingId", "rightAlongsideId", "rightFollowingId")
TRACKS_COLUMNS = (
    Column("frame", "int"), Column("id", "int"),
    *(Column(name, "float") for name in ("x", "y", "width", "height", "xVelocity", "yVelocity",
                                         "xAcceleration", "yAcceleration")),
    *(Column(name, "float", True) for name in ("frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
                                               "precedingXVelocity")),
    *(Column(name, "int", True) for name in NEIGHBOUR_COLUMNS),
    Column("laneId", "int", True),
)
