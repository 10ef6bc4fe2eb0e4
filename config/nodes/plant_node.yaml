# Defaults of plant_node's parameters (the node's ParamSpec table describes each: unit, range).
# Same layout as `--ros-args --params-file`; a key the node does not declare is an error.
plant_node:
  ros__parameters:
    # period of the node's /diagnostics status (s)
    diagnostics_period: 1.0
