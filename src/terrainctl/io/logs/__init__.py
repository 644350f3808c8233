"""Robot logs: ROS1 bags, ROS2 bags (sqlite3 / MCAP) and raw MCAP files, read into records.

formats (which reader a file needs), sources (opening and iterating a log), mcap_chunks /
ros1_chunks / bulk / decode (bulk decoding of fixed-layout messages), messages (per-message
conversion to rows), pointcloud, routing (topic → modality), records, capture (one
recording → canonical capture tables) and parquet_input (Parquet recordings).

May import: other io/ modules, features.inputs (the array contracts), core/ types,
:mod:`terrainctl.errors`. Never stages/ or cli/.
"""
