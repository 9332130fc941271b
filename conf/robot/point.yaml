# Point robot: the root is the subtask space itself (identity task map)
name: point
