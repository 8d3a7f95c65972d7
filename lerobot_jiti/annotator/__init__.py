"""The Elegance Segment Annotator and Reward Validation Viewer (`lerobot-jiti-annotator`).

`source` opens a dataset read-only, `store` owns the segments file (locking, validation, atomic writes),
`presets` holds the tasks' implicit constraints, `curves` the rewards/returns shown, `server` the HTTP API,
`static/` the page, `plot` the PNGs, `cli` the command.
"""
