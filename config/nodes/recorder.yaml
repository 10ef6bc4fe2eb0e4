# Defaults of the MCAP recorder (lancelet_ros/nodes/recorder.py, PARAMS).
recorder:
  ros__parameters:
    path: recording.mcap
    topics: []            # empty: every topic
    exclude: [/rosout, /parameter_events]
    discovery_period: 0.5 # s, wall clock; 0: only when discover() is called
    chunk_size: 1048576   # bytes held in memory before a chunk is written
    compression: zstd     # none, zstd or lz4
    take_period: 0.02     # s, wall clock: messages taken in one go; 0: a callback each
