"""`--env.type=libero_elegant`: the LIBERO-Elegant benchmark (tasks, ITC monitors, Elegant Success Rate)."""
